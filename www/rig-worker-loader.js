// Loads the rig worker (web/rig-worker, built by Trunk as lab-web-rig.js + lab-web-rig_bg.wasm).
//
// The page posts its request right after `new Worker(...)`, usually before the wasm module has
// been compiled and its `start` has installed the real message handler. A message that arrives
// while `self.onmessage` is unset is dropped by the browser, so hold early messages here and
// replay them, in order, once the module is running.
const early = [];
self.onmessage = (e) => early.push(e);
importScripts('./lab-web-rig.js');
wasm_bindgen({ module_or_path: './lab-web-rig_bg.wasm' }).then(
  () => {
    for (const e of early.splice(0)) self.onmessage(e);
  },
  (err) => self.postMessage({ type: 'error', message: `the rig worker's wasm module did not load: ${err}` }),
);

// The browser tests' bridge to the emulated rig: `lab-native emulate` on a pty, and a minimal
// WebSocket server (RFC 6455, binary frames only, no extensions) that relays bytes between one
// WebSocket client — the page's rig worker, opened with `?rig-relay=ws://127.0.0.1:PORT` — and the
// emulator's pty. Used only by tests: a browser cannot open a pty, and Web Serial needs a USB device.
import http from 'node:http';
import crypto from 'node:crypto';
import fs from 'node:fs';
import tty from 'node:tty';
import { spawn, execFile } from 'node:child_process';

const WS_GUID = '258EAFA5-E914-47DA-95CA-C5AB0DC85B11';

/** Start `lab-native emulate ARGS…`; resolves with its pty path once it printed it. */
export function startEmulator(labNative, args) {
  return new Promise((resolve, reject) => {
    const child = spawn(labNative, ['emulate', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    let err = '';
    const timer = setTimeout(() => reject(new Error(`emulate printed no pty path in 10 s: ${err}`)), 10_000);
    child.stdout.on('data', (d) => {
      out += d;
      const nl = out.indexOf('\n');
      if (nl >= 0) { clearTimeout(timer); resolve({ child, path: out.slice(0, nl).trim(), stderr: () => err }); }
    });
    child.stderr.on('data', (d) => { err += d; });
    child.on('exit', (code) => { clearTimeout(timer); if (!out.includes('\n')) reject(new Error(`emulate exited ${code}: ${err}`)); });
  });
}

/** Stop an emulator (SIGINT: it ends its log) and wait for it. */
export function stopEmulator(emu) {
  return new Promise((resolve) => {
    if (emu.child.exitCode !== null) { resolve(emu.child.exitCode); return; }
    emu.child.on('exit', (code) => resolve(code));
    emu.child.kill('SIGINT');
    setTimeout(() => { if (emu.child.exitCode === null) emu.child.kill('SIGKILL'); }, 3000);
  });
}

/** One WebSocket frame (server → client: unmasked, FIN, binary). */
function frame(payload, opcode = 0x2) {
  const n = payload.length;
  const head = n < 126 ? Buffer.from([0x80 | opcode, n])
    : n < 65536 ? Buffer.from([0x80 | opcode, 126, n >> 8, n & 0xff])
      : (() => { const b = Buffer.alloc(10); b[0] = 0x80 | opcode; b[1] = 127; b.writeBigUInt64BE(BigInt(n), 2); return b; })();
  return Buffer.concat([head, payload]);
}

/**
 * The relay: `relay.target` is the pty path the next WebSocket connection is joined to (a test
 * sets it before the page connects). Resolves with `{ url, close, stats }`.
 */
export function startRelay() {
  const relay = { target: null, stats: { toPty: 0, fromPty: 0, connections: 0 }, turnaroundMs: [] };
  const server = http.createServer((_req, res) => { res.writeHead(426); res.end('WebSocket only'); });
  const sockets = new Set();
  server.on('upgrade', (req, socket) => {
    const key = req.headers['sec-websocket-key'];
    if (!key || !relay.target) { socket.destroy(); return; }
    const accept = crypto.createHash('sha1').update(key + WS_GUID).digest('base64');
    socket.write(`HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Accept: ${accept}\r\n\r\n`);
    socket.setNoDelay(true);
    sockets.add(socket);
    relay.stats.connections++;
    // The pty: read through a tty stream (epoll, not the thread pool); written at once through a
    // second, non-blocking descriptor (a write through the thread pool queues behind the load and
    // falls behind the 2 ms period; a device that stops reading gets its bytes dropped, as a full
    // USB buffer would, instead of stalling the frames it still sends).
    const fd = fs.openSync(relay.target, fs.constants.O_RDWR | fs.constants.O_NOCTTY);
    const wfd = fs.openSync(relay.target, fs.constants.O_WRONLY | fs.constants.O_NOCTTY | fs.constants.O_NONBLOCK);
    const pty = new tty.ReadStream(fd);
    let closed = false;
    const close = () => {
      if (closed) return;
      closed = true;
      sockets.delete(socket);
      pty.destroy();
      for (const d of [wfd, fd]) { try { fs.closeSync(d); } catch { /* already closed */ } }
      try { socket.end(frame(Buffer.alloc(0), 0x8)); } catch { /* gone */ }
      socket.destroy();
    };
    let lastFromPty = 0;
    pty.on('data', (d) => { lastFromPty = performance.now(); relay.stats.fromPty += d.length; if (!closed) socket.write(frame(d)); });
    pty.on('error', close);
    pty.on('end', close);
    let buf = Buffer.alloc(0);
    socket.on('data', (d) => {
      buf = Buffer.concat([buf, d]);
      for (;;) {
        if (buf.length < 2) return;
        const opcode = buf[0] & 0x0f;
        let len = buf[1] & 0x7f;
        let off = 2;
        if (len === 126) { if (buf.length < 4) return; len = buf.readUInt16BE(2); off = 4; }
        else if (len === 127) { if (buf.length < 10) return; len = Number(buf.readBigUInt64BE(2)); off = 10; }
        const masked = (buf[1] & 0x80) !== 0;
        const maskOff = off;
        if (masked) off += 4;
        if (buf.length < off + len) return;
        const payload = Buffer.from(buf.subarray(off, off + len));
        if (masked) for (let i = 0; i < len; i++) payload[i] ^= buf[maskOff + (i & 3)];
        buf = buf.subarray(off + len);
        if (opcode === 0x8) { close(); return; }
        if (opcode === 0x9) { socket.write(frame(payload, 0xA)); continue; }
        if (opcode === 0x2 || opcode === 0x0 || opcode === 0x1) {
          relay.stats.toPty += payload.length;
          // The relay's view of the round trip: the last bytes from the pty to these from the page.
          if (relay.turnaroundMs.length < 100_000) relay.turnaroundMs.push(performance.now() - lastFromPty);
          try { fs.writeSync(wfd, payload); } catch { relay.stats.dropped = (relay.stats.dropped || 0) + payload.length; }
        }
      }
    });
    socket.on('close', close);
    socket.on('error', close);
  });
  return new Promise((resolve) => {
    server.listen(0, '127.0.0.1', () => {
      const { port } = server.address();
      resolve({
        relay,
        url: `ws://127.0.0.1:${port}`,
        close: () => new Promise((r) => { for (const s of sockets) s.destroy(); server.close(() => r()); }),
      });
    });
  });
}

/**
 * On a loaded machine the path page ⇄ relay ⇄ emulator misses the bridge's 2 ms deadlines when the
 * scheduler makes it wait. Where permitted (root), give the threads on that path SCHED_FIFO: this
 * process (the relay), the browser's network service, and in the renderers the dedicated workers and
 * the IO threads that hand them the WebSocket's messages. The emulator runs with `--realtime` itself.
 * Only this process's own browser: the suite runs another Chromium beside this one (the page's tests),
 * whose training workers, put on SCHED_FIFO at the rig's priority, would keep the rig path off the
 * cores they spin on (seen: every Command late at the emulated bridge from the first State).
 * Returns what it did, for the log; nothing is changed where `chrt` is refused.
 */
export async function boostRigPath({ priority = 40, workersOnly = false } = {}) {
  // Asynchronous `chrt` calls: this process is the relay, and a synchronous child process per thread
  // would block its event loop for longer than the bridge's watchdog.
  const jobs = [];
  const chrt = (tid, label) => jobs.push(new Promise((resolve) => {
    execFile('chrt', ['-f', '-p', String(priority), String(tid)], (err) => resolve(err ? null : label));
  }));
  const tasks = (pid) => { try { return fs.readdirSync(`/proc/${pid}/task`); } catch { return []; } };
  const comm = (pid, tid) => { try { return fs.readFileSync(`/proc/${pid}/task/${tid}/comm`, 'utf8').trim(); } catch { return ''; } };
  // Whether `pid` descends from this process (the browser playwright-core launched for these tests).
  const ppid = (pid) => {
    try {
      const stat = fs.readFileSync(`/proc/${pid}/stat`, 'utf8');
      return Number(stat.slice(stat.lastIndexOf(')') + 2).split(' ')[1]);
    } catch { return 0; }
  };
  const ours = (pid) => {
    for (let p = Number(pid), hops = 0; p > 1 && hops < 64; p = ppid(p), hops++) if (p === process.pid) return true;
    return false;
  };
  if (!workersOnly) for (const tid of tasks(process.pid)) chrt(tid, `relay:${comm(process.pid, tid)}`);
  for (const pid of fs.readdirSync('/proc').filter((p) => /^\d+$/.test(p))) {
    if (!ours(pid)) continue;
    let cmd = '';
    try { cmd = fs.readFileSync(`/proc/${pid}/cmdline`, 'utf8'); } catch { continue; }
    if (!/chrom/.test(cmd)) continue;
    const network = cmd.includes('network.mojom.NetworkService');
    const renderer = cmd.includes('--type=renderer');
    if ((!network || workersOnly) && !renderer) continue;
    for (const tid of tasks(pid)) {
      const name = comm(pid, tid);
      if (name === 'DedicatedWorker' || (!workersOnly && (network || name.startsWith('Chrome_ChildIOT')))) {
        chrt(tid, `${network ? 'network' : 'renderer'}:${name}`);
      }
    }
  }
  return (await Promise.all(jobs)).filter(Boolean);
}

// The browser tests' bridge to the emulated rig: `lab-native emulate` on a pty, and a minimal
// WebSocket server (RFC 6455, binary frames only, no extensions) that relays bytes between one
// WebSocket client — the page's rig worker, opened with `?rig-relay=ws://127.0.0.1:PORT` — and the
// emulator's pty. Used only by tests: a browser cannot open a pty, and Web Serial needs a USB device.
import http from 'node:http';
import crypto from 'node:crypto';
import fs from 'node:fs';
import tty from 'node:tty';
import { spawn } from 'node:child_process';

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
  const relay = { target: null, stats: { toPty: 0, fromPty: 0, connections: 0 } };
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
    // The pty: read through a tty stream (epoll, not the thread pool); writes in order, never blocking
    // the event loop (a device that stops reading must not stall the frames it still sends).
    const fd = fs.openSync(relay.target, fs.constants.O_RDWR | fs.constants.O_NOCTTY);
    const pty = new tty.ReadStream(fd);
    let writing = Promise.resolve();
    let closed = false;
    const close = () => {
      if (closed) return;
      closed = true;
      sockets.delete(socket);
      pty.destroy();
      writing.finally(() => { try { fs.closeSync(fd); } catch { /* already closed */ } });
      try { socket.end(frame(Buffer.alloc(0), 0x8)); } catch { /* gone */ }
      socket.destroy();
    };
    pty.on('data', (d) => { relay.stats.fromPty += d.length; if (!closed) socket.write(frame(d)); });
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
          writing = writing.then(() => new Promise((resolve) => fs.write(fd, payload, () => resolve())));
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

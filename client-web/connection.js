// The one WebSocket to vlic-server (docs/protocol.md): hello, request ids with their
// replies, binary frames, and reconnecting with backoff when the server goes away.
// Nothing here logs to the console: the page's tests treat any console error as a bug,
// and server errors are shown to the user by the app instead.

const BACKOFF_MIN_MS = 250;
const BACKOFF_MAX_MS = 4000;
// A connection that ends after this long without a message from the page ended because
// the page was idle (the server closes silent sessions: its idle timeout, 300 s by
// default). It opens again on the user's return (wake()), not at once: a forgotten tab
// must not hold a session slot for ever.
const IDLE_MS = 60000;

/** An error reply (or a local reason such as "disconnected") as a value, not a throw. */
export class ServerError {
  constructor(code, message) {
    this.code = code;
    this.message = message;
  }
  toString() {
    return `${this.code}: ${this.message}`;
  }
}

export class Connection {
  /**
   * handlers: onState(state), onOpen(welcome) after every successful hello, onFrame(header,
   * bytes), onError(ServerError) for errors nobody asked for (no id, or no handler),
   * onSent(msg) for the test hook, onBye(reason).
   */
  constructor(url, token, handlers) {
    this.url = url;
    this.token = token;
    this.h = handlers;
    this.ws = null;
    this.nextId = 1;  // increasing over the page's life, across reconnects
    this.pending = new Map();  // id -> {type, resolve, reject, progress}
    this.state = 'connecting';
    this.authed = false;
    this.refused = false;
    this.idleBye = false;  // the server said bye "idle": its close is an idle one
    this.backoff = BACKOFF_MIN_MS;
    this.retryTimer = 0;
    this.lastSend = performance.now();
  }

  setState(s) {
    if (this.state === s) return;
    this.state = s;
    this.h.onState?.(s);
  }

  start() {
    this.open();
  }

  open() {
    this.retryTimer = 0;
    let ws;
    try {
      ws = new WebSocket(this.url);
    } catch (e) {
      // A malformed URL: nothing to retry.
      this.setState('refused');
      this.h.onError?.(new ServerError('bad_url', String(e.message || e)));
      return;
    }
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    this.authed = false;
    ws.onopen = () => {
      this.send({ type: 'hello', token: this.token, client: 'vlic-web' }, {
        resolve: (welcome) => {
          this.authed = true;
          this.backoff = BACKOFF_MIN_MS;
          this.setState('connected');
          this.h.onOpen?.(welcome);
        },
        reject: (err) => {
          if (err.code === 'bad_token') {
            this.refused = true;
            this.setState('refused');
          } else if (err.code !== 'disconnected') {
            this.h.onError?.(err);
          }
        },
      }, /* beforeAuth */ true);
    };
    ws.onmessage = (ev) => this.onMessage(ev.data);
    ws.onerror = () => {
      // The close event follows; it decides about retrying.
    };
    ws.onclose = () => this.onClose(ws);
  }

  onClose(ws) {
    if (ws !== this.ws) return;
    this.ws = null;
    this.authed = false;
    for (const [, p] of this.pending) p.reject?.(new ServerError('disconnected', 'connection closed'));
    this.pending.clear();
    this.h.onDisconnect?.();
    if (this.refused) {
      this.setState('refused');
      return;
    }
    if (this.idleBye || performance.now() - this.lastSend > IDLE_MS) {
      this.idleBye = false;
      this.setState('idle');
      return;
    }
    this.setState('reconnecting');
    const delay = this.backoff;
    this.backoff = Math.min(BACKOFF_MAX_MS, this.backoff * 2);
    this.retryTimer = setTimeout(() => this.open(), delay);
  }

  /** After an idle close: the user is back, connect again. */
  wake() {
    if (this.state !== 'idle') return;
    this.lastSend = performance.now();
    this.backoff = BACKOFF_MIN_MS;
    this.setState('connecting');
    this.open();
  }

  /**
   * Sends {v, id, type, ...msg}; `p` = {resolve, reject, progress} receives the reply with
   * this id (a frame for render). Returns the id, or 0 when not connected (rejected at once
   * with "disconnected": the app re-sends its whole view after reconnecting anyway).
   */
  send(msg, p = {}, beforeAuth = false) {
    const ws = this.ws;
    if (!ws || ws.readyState !== WebSocket.OPEN || (!this.authed && !beforeAuth)) {
      p.reject?.(new ServerError('disconnected', 'not connected'));
      return 0;
    }
    const id = this.nextId++;
    const full = { v: 1, id, ...msg };
    this.pending.set(id, { type: msg.type, ...p });
    this.lastSend = performance.now();
    ws.send(JSON.stringify(full));
    this.h.onSent?.(full.type === 'hello' ? { ...full, token: '***' } : full);
    return id;
  }

  /** Promise form of send, for sequential steps; always rejects with a ServerError. */
  call(msg, progress) {
    return new Promise((resolve, reject) => this.send(msg, { resolve, reject, progress }));
  }

  onMessage(data) {
    if (typeof data !== 'string') {
      this.onBinary(data);
      return;
    }
    let m;
    try {
      m = JSON.parse(data);
    } catch {
      this.h.onError?.(new ServerError('bad_json', 'the server sent a message that is not JSON'));
      return;
    }
    if (m.type === 'bye') {
      // The server closes next. "shutdown": onClose reconnects; "idle": the page was left
      // alone, and it connects again on the user's return. Our own bye is never sent.
      if (m.reason === 'idle') this.idleBye = true;
      this.h.onBye?.(m.reason);
    }
    const p = m.id !== undefined ? this.pending.get(m.id) : undefined;
    if (m.type === 'progress') {
      p?.progress?.(m);
      return;
    }
    if (m.type === 'error' && m.code === 'bad_token') {
      this.refused = true;
      this.setState('refused');
    }
    if (!p) {
      if (m.type === 'error') this.h.onError?.(new ServerError(m.code, m.message));
      return;
    }
    this.pending.delete(m.id);
    if (m.type === 'error') {
      const err = new ServerError(m.code, m.message);
      if (p.reject) p.reject(err);
      else this.h.onError?.(err);
    } else {
      p.resolve?.(m);
    }
  }

  onBinary(buf) {
    const bytes = new Uint8Array(buf);
    if (bytes.length < 4) return;
    const n = bytes[0] | (bytes[1] << 8) | (bytes[2] << 16) | (bytes[3] << 24);
    if (n < 0 || 4 + n > bytes.length) return;
    let header;
    try {
      header = JSON.parse(new TextDecoder().decode(bytes.subarray(4, 4 + n)));
    } catch {
      return;
    }
    const image = bytes.subarray(4 + n);
    // The frame first, then its request's answer: the answer may send the next render at
    // once, which must come after this frame's arrival.
    this.h.onFrame?.(header, image);
    // A still frame carries the id of a request already answered by its interactive frame.
    if (!header.still) {
      const p = this.pending.get(header.id);
      if (p) {
        this.pending.delete(header.id);
        p.resolve?.(header);
      }
    }
  }
}

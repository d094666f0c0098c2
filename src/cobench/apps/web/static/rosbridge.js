// A small rosbridge v2 client: JSON over one WebSocket (subscribe, advertise, publish,
// call_service with id matching), reconnecting with backoff. Subscriptions and
// advertisements are remembered and restored after a reconnect.

export class Ros {
  /** @param {string} url  ws://host:port/ */
  constructor(url, { minDelay = 250, maxDelay = 4000, serviceTimeout = 10000 } = {}) {
    this.url = url;
    this.minDelay = minDelay;
    this.maxDelay = maxDelay;
    this.serviceTimeout = serviceTimeout;
    this.socket = null;
    this.connected = false;
    this.closed = false;
    this.delay = minDelay;
    this.nextId = 1;
    this.topics = new Map(); // topic -> {type, callbacks: Set, id, throttle}
    this.advertised = new Map(); // topic -> type
    this.pending = new Map(); // call id -> {resolve, reject, timer}
    this.listeners = { connection: new Set(), close: new Set(), status: new Set() };
    this.connect();
  }

  /** Listen for "connection", "close" or "status" (the gateway's status messages). */
  on(event, callback) {
    this.listeners[event].add(callback);
    if (event === "connection" && this.connected) callback();
    return () => this.listeners[event].delete(callback);
  }

  emit(event, value) {
    for (const callback of this.listeners[event]) callback(value);
  }

  connect() {
    if (this.closed) return;
    const socket = new WebSocket(this.url);
    this.socket = socket;
    socket.onopen = () => {
      this.connected = true;
      this.delay = this.minDelay;
      for (const [topic, type] of this.advertised) this.send({ op: "advertise", topic, type });
      for (const [topic, entry] of this.topics) this.sendSubscribe(topic, entry);
      this.emit("connection");
    };
    socket.onmessage = (event) => this.receive(event.data);
    socket.onclose = () => {
      const was = this.connected;
      this.connected = false;
      this.socket = null;
      for (const [id, call] of this.pending) {
        clearTimeout(call.timer);
        call.reject(new Error("the connection to the robot closed"));
        this.pending.delete(id);
      }
      if (was) this.emit("close");
      if (!this.closed) {
        setTimeout(() => this.connect(), this.delay);
        this.delay = Math.min(this.maxDelay, this.delay * 2);
      }
    };
    socket.onerror = () => {}; // onclose follows and reconnects
  }

  close() {
    this.closed = true;
    if (this.socket) this.socket.close();
  }

  send(message) {
    if (!this.connected || !this.socket) return false;
    this.socket.send(JSON.stringify(message));
    return true;
  }

  receive(text) {
    let message;
    try {
      message = JSON.parse(text);
    } catch {
      return;
    }
    if (message.op === "publish") {
      const entry = this.topics.get(message.topic);
      if (entry) for (const callback of entry.callbacks) callback(message.msg);
    } else if (message.op === "service_response") {
      const call = this.pending.get(message.id);
      if (!call) return;
      this.pending.delete(message.id);
      clearTimeout(call.timer);
      if (message.result === false) {
        const text = typeof message.values === "string" ? message.values : JSON.stringify(message.values);
        call.reject(new Error(text || "the service failed"));
      } else {
        call.resolve(message.values);
      }
    } else if (message.op === "status") {
      const call = message.id !== undefined ? this.pending.get(message.id) : undefined;
      if (call && message.level === "error") {
        this.pending.delete(message.id);
        clearTimeout(call.timer);
        call.reject(new Error(message.msg));
      }
      this.emit("status", message);
    }
  }

  sendSubscribe(topic, entry) {
    const message = { op: "subscribe", id: entry.id, topic, type: entry.type };
    if (entry.throttle) message.throttle_rate = entry.throttle;
    this.send(message);
  }

  /** Call callback(msg) for each message on topic; returns a function that unsubscribes. */
  subscribe(topic, type, callback, { throttle = 0 } = {}) {
    let entry = this.topics.get(topic);
    if (!entry) {
      entry = { type, callbacks: new Set(), id: `subscribe:${topic}:${this.nextId++}`, throttle };
      this.topics.set(topic, entry);
      this.sendSubscribe(topic, entry);
    }
    entry.callbacks.add(callback);
    return () => {
      entry.callbacks.delete(callback);
      if (entry.callbacks.size === 0 && this.topics.get(topic) === entry) {
        this.topics.delete(topic);
        this.send({ op: "unsubscribe", id: entry.id, topic });
      }
    };
  }

  advertise(topic, type) {
    if (this.advertised.get(topic) === type) return;
    this.advertised.set(topic, type);
    this.send({ op: "advertise", topic, type });
  }

  /** Publish msg on an advertised topic; false when not connected (the message is dropped). */
  publish(topic, msg) {
    return this.send({ op: "publish", topic, msg });
  }

  /** Call a service; resolves with the reply's values, rejects with the refusal or a timeout. */
  callService(service, args, { timeout = this.serviceTimeout } = {}) {
    return new Promise((resolve, reject) => {
      const id = `call_service:${service}:${this.nextId++}`;
      if (!this.send({ op: "call_service", id, service, args })) {
        reject(new Error("not connected to the robot"));
        return;
      }
      const timer = setTimeout(() => {
        this.pending.delete(id);
        reject(new Error(`${service} did not answer within ${timeout / 1000} s`));
      }, timeout);
      this.pending.set(id, { resolve, reject, timer });
    });
  }
}

// behave live viewer: a /v1/frames subscriber (protocols.md §2.2) drawing an inline-SVG face, scrolling
// channel curves and the stream's numbers. No library, no network beyond the daemon, and no console
// output: every state (connection, errors, audio) is shown in the page.
'use strict';

(() => {
  // ---- Constants ------------------------------------------------------------------------------

  const PROTOCOL_CHANNELS = {
    au: ['AU01_r', 'AU02_r', 'AU04_r', 'AU05_r', 'AU06_r', 'AU07_r', 'AU09_r', 'AU10_r', 'AU12_r', 'AU14_r',
      'AU15_r', 'AU17_r', 'AU20_r', 'AU23_r', 'AU25_r', 'AU26_r', 'AU45_r'],
    head: ['pose_Rx', 'pose_Ry', 'pose_Rz'],
    gaze: ['gaze_0_x', 'gaze_0_y', 'gaze_0_z', 'gaze_1_x', 'gaze_1_y', 'gaze_1_z'],
    gaze_angle: ['gaze_angle_x', 'gaze_angle_y'],
  };
  const DEFAULT_CHANNELS = ['AU01_r', 'AU12_r', 'AU25_r', 'AU45_r', 'pose_Rx', 'pose_Ry', 'gaze_angle_x'];
  const DESCRIPTIONS = {
    AU01_r: 'inner brow raiser', AU02_r: 'outer brow raiser', AU04_r: 'brow lowerer', AU05_r: 'upper lid raiser',
    AU06_r: 'cheek raiser', AU07_r: 'lid tightener', AU09_r: 'nose wrinkler', AU10_r: 'upper lip raiser',
    AU12_r: 'lip corner puller', AU14_r: 'dimpler', AU15_r: 'lip corner depressor', AU17_r: 'chin raiser',
    AU20_r: 'lip stretcher', AU23_r: 'lip tightener', AU25_r: 'lips part', AU26_r: 'jaw drop', AU45_r: 'blink',
    pose_Rx: 'pitch (+ down)', pose_Ry: 'yaw (+ image-left)', pose_Rz: 'roll (+ top image-right)',
    gaze_0_x: 'right eye x', gaze_0_y: 'right eye y', gaze_0_z: 'right eye z',
    gaze_1_x: 'left eye x', gaze_1_y: 'left eye y', gaze_1_z: 'left eye z',
    gaze_angle_x: 'gaze x (+ image-right)', gaze_angle_y: 'gaze y (+ down)',
  };
  const GROUP_TITLES = { au: 'Action units (0–5)', head: 'Head (rad)', gaze_angle: 'Gaze angle (rad)', gaze: 'Gaze vectors' };
  const HISTORY_S = 10;            // curves window
  const KEEP_S = 14;               // frames kept (curves + audio buffer)
  const AGE_WINDOW_MS = 10000;     // window of the frame-age baseline
  const BACKOFF_S = [0.5, 1, 2, 4, 5];
  const AUDIO_LEAD_S = 0.2;        // frames buffered ahead of the audio clock when voice starts
  const STORAGE_KEY = 'behave.viewer.channels';
  // The style of an agent stream (protocols: {"type":"style"}): Greta's expressivity parameters and
  // the gains of the generated motion. `def` is the neutral value the Reset button sends.
  const STYLE_FIELDS = [
    { k: 'oac', group: 'expr', name: 'Activation', min: -1, max: 1, def: 0,
      tip: 'OAC, overall activation: how much and how often movements occur (< 0 fewer, > 0 more).' },
    { k: 'spc', group: 'expr', name: 'Spatial', min: -1, max: 1, def: 0,
      tip: 'SPC, spatial extent: the amplitude of movements around the neutral pose (× 2^spc).' },
    { k: 'tmp', group: 'expr', name: 'Temporal', min: -1, max: 1, def: 0,
      tip: 'TMP, temporal extent: the speed of movements (< 0 slower, > 0 quicker).' },
    { k: 'fld', group: 'expr', name: 'Fluidity', min: -1, max: 1, def: 0,
      tip: 'FLD, fluidity: > 0 smoother movements (less jerk), < 0 jerkier.' },
    { k: 'pwr', group: 'expr', name: 'Power', min: -1, max: 1, def: 0,
      tip: 'PWR, power: > 0 sharper peaks, < 0 softer ones.' },
    { k: 'rep', group: 'expr', name: 'Repetition', min: -1, max: 1, def: 0,
      tip: 'REP, repetition: how often a back-channel nod repeats.' },
    { k: 'head', group: 'gain', name: 'Head', min: 0, max: 2, def: 1,
      tip: 'Gain of the head rotation (0 = still, facing the partner; 1 = as generated).' },
    { k: 'gaze', group: 'gain', name: 'Gaze', min: 0, max: 2, def: 1,
      tip: 'Gain of the gaze (0 = on the partner; 1 = as generated).' },
    { k: 'eyebrows', group: 'gain', name: 'Eyebrows', min: 0, max: 2, def: 1,
      tip: 'Gain of the brow action units AU01, AU02, AU04 (0 = still brows; 1 = as generated).' },
    { k: 'mouth', group: 'gain', name: 'Mouth', min: 0, max: 2, def: 1,
      tip: 'Gain of the mouth action units AU10–AU26 (0 = a closed, neutral mouth; 1 = as generated).' },
    { k: 'blink', group: 'gain', name: 'Blink rate', min: 0, max: 2, def: 1,
      tip: 'Gain of the blink rate (0 = no blinks; 1 = as generated; 2 = twice as often).' },
  ];
  const STYLE_STEP = 0.05;
  const STYLE_SEND_MS = 100;       // at most ~10 style messages per second while a slider moves
  const STYLE_QUIET_S = 1.2;       // after our last style message, beyond the latency: frames' styles may be older
  const STYLE_ERRORS = new Set(['bad_style', 'not_agent', 'not_found', 'internal', 'unexpected_message', 'bad_json']);
  const MODES = { speaking: 'speaking', listening: 'listening', idle: 'idle' };
  const PALETTE_LIGHT = ['#2f6feb', '#cf222e', '#1a7f37', '#8250df', '#9a6700', '#0a7d8c', '#c2185b', '#57606a'];
  const PALETTE_DARK = ['#6ea0ff', '#ff7b72', '#4ac26b', '#c297ff', '#d4a72c', '#39c5cf', '#f778ba', '#9aa3ad'];

  // ---- Helpers --------------------------------------------------------------------------------

  const $ = (id) => document.getElementById(id);
  const clamp = (x, lo, hi) => (x < lo ? lo : x > hi ? hi : x);
  const lerp = (a, b, u) => a + (b - a) * u;
  const num = (x) => (Number.isFinite(x) ? x : 0);
  const f1 = (x) => fixed(x, 1);
  const f2 = (x) => fixed(x, 2);
  function fixed(x, d) {
    const s = num(x).toFixed(d);
    return /^-0(\.0*)?$/.test(s) ? s.slice(1) : s;
  }
  const mod = (a, m) => ((a % m) + m) % m;
  const attrCache = new Map();
  // Sets an attribute only when its text changes (the face has ~60 of them, updated per frame).
  function setAttr(id, name, value) {
    const key = id + '|' + name;
    if (attrCache.get(key) === value) return;
    const el = $(id);
    if (!el) return;
    el.setAttribute(name, value);
    attrCache.set(key, value);
  }
  function setText(id, text) {
    const el = $(id);
    if (el && el.textContent !== text) el.textContent = text;
  }
  function storageGet(key) {
    try { return window.localStorage.getItem(key); } catch (e) { return null; }
  }
  function storageSet(key, value) {
    try { window.localStorage.setItem(key, value); } catch (e) { /* private mode: not kept */ }
  }

  // ---- State ----------------------------------------------------------------------------------

  const params = new URLSearchParams(location.search);
  const token = params.get('token') || '';
  const validStream = (s) => s === 'auto' || /^[A-Za-z0-9_.-]{1,32}$/.test(s);

  const S = {
    target: validStream(params.get('stream') || '') ? params.get('stream') : 'auto',
    ws: null,
    connected: false,
    hello: null,
    names: [],                // flat channel names in hello order
    groups: [],               // [{group, names, offset}]
    idx: new Map(),           // name -> flat index
    framesTotal: 0,
    lastSeq: -1,
    dropped: 0,
    arrivals: [],             // arrival times (ms) of the last second
    offsets: [],              // {at, off}: arrival − t (s), last AGE_WINDOW_MS
    ages: [],                 // {at, age}
    lastAge: NaN,
    history: [],              // {t, seq, v}: the frames of the last KEEP_S seconds
    shown: null,
    dirty: true,
    backoff: 0,
    retryAt: 0,
    retryTimer: 0,
    closeReason: '',
    lastEnd: null,
    seen: new Set(['auto']),
    mirror: true,
    selected: loadSelection(),
    audio: { state: 'none', why: '', el: null, url: '', base: 0, lastCT: 0, resyncs: 0, settleAt: 0 },
    noticeTimer: 0,
    theme: null,
    mode: '',
    style: null,              // the style in effect (all fields), from the hello, frames and acks
    styleUi: { pending: {}, queue: [], lastSend: 0, timer: 0, held: '', lastInput: { k: '', x: NaN }, quietUntil: 0, skipped: false, error: '' },
  };

  function loadSelection() {
    const raw = storageGet(STORAGE_KEY);
    if (raw) {
      try {
        const v = JSON.parse(raw);
        if (Array.isArray(v) && v.every((x) => typeof x === 'string')) return v;
      } catch (e) { /* ignored: defaults */ }
    }
    return DEFAULT_CHANNELS.slice();
  }

  // ---- Page state -----------------------------------------------------------------------------

  function setState(state, text) {
    document.body.dataset.state = state;
    setText('status-text', text);
  }
  function setConnected(on) {
    S.connected = on;
    document.body.dataset.connected = on ? 'true' : 'false';
    updateAudioUi();
    updateStyleUi();
  }
  function notice(text) {
    setText('notice', text);
    clearTimeout(S.noticeTimer);
    S.noticeTimer = setTimeout(() => setText('notice', ''), 10000);
  }

  // ---- Channels -------------------------------------------------------------------------------

  function setChannels(channels) {
    const groups = [];
    const names = [];
    for (const group of Object.keys(channels)) {
      const list = Array.isArray(channels[group]) ? channels[group].map(String) : [];
      groups.push({ group, names: list, offset: names.length });
      names.push(...list);
    }
    const same = names.length === S.names.length && names.every((n, i) => n === S.names[i]);
    S.groups = groups;
    if (same) return;
    S.names = names;
    S.idx = new Map(names.map((n, i) => [n, i]));
    S.history = [];
    S.shown = null;
    buildPicker();
  }

  function buildPicker() {
    const body = $('picker-body');
    if (!body) return;
    body.textContent = '';
    for (const g of S.groups) {
      const fs = document.createElement('fieldset');
      fs.className = 'group-' + g.group;
      const lg = document.createElement('legend');
      lg.textContent = GROUP_TITLES[g.group] || g.group;
      fs.appendChild(lg);
      for (const name of g.names) {
        const label = document.createElement('label');
        const box = document.createElement('input');
        box.type = 'checkbox';
        box.value = name;
        box.checked = S.selected.includes(name);
        box.addEventListener('change', onPick);
        label.appendChild(box);
        label.appendChild(document.createTextNode(' ' + shortName(name)));
        label.title = DESCRIPTIONS[name] || name;
        fs.appendChild(label);
      }
      body.appendChild(fs);
    }
  }
  function onPick() {
    const boxes = document.querySelectorAll('#picker-body input[type=checkbox]');
    S.selected = Array.from(boxes).filter((b) => b.checked).map((b) => b.value);
    storageSet(STORAGE_KEY, JSON.stringify(S.selected));
    S.dirty = true;
  }
  function shortName(name) {
    return name.endsWith('_r') && name.startsWith('AU') ? name.slice(0, -2) : name;
  }

  // ---- Connection -----------------------------------------------------------------------------

  function wsUrl() {
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    let q = '?stream=' + encodeURIComponent(S.target);
    if (token) q += '&token=' + encodeURIComponent(token);
    return proto + '//' + location.host + '/v1/frames' + q;
  }

  function connect() {
    clearTimeout(S.retryTimer);
    S.retryAt = 0;
    $('retry-now').hidden = true;
    setState('connecting', 'connecting to ' + S.target + '…');
    let ws;
    try {
      ws = new WebSocket(wsUrl());
    } catch (e) {
      scheduleRetry('cannot open the WebSocket');
      return;
    }
    S.ws = ws;
    S.closeReason = '';
    ws.onopen = () => {
      if (ws !== S.ws) return;
      setConnected(true);
      setState('waiting', 'connected, waiting for hello');
    };
    ws.onmessage = (ev) => {
      if (ws !== S.ws || typeof ev.data !== 'string') return;
      let m;
      try {
        m = JSON.parse(ev.data);
      } catch (e) {
        notice('unreadable message from the daemon');
        return;
      }
      try {
        onMessage(m);
      } catch (e) {
        notice('message not understood: ' + (e && e.message ? e.message : e));
      }
    };
    ws.onerror = () => { /* the close event follows */ };
    ws.onclose = (ev) => {
      if (ws !== S.ws) return;
      S.ws = null;
      setConnected(false);
      onDisconnected(ev);
    };
  }

  function disconnect() {
    const ws = S.ws;
    S.ws = null;
    if (ws) {
      try { ws.close(1000); } catch (e) { /* already closing */ }
    }
    setConnected(false);
  }

  function onDisconnected(ev) {
    audioReset();
    S.hello = null;
    setMode('');
    styleForgetRequests();
    updateStyleUi();
    let why = S.closeReason;
    if (!why) {
      if (ev.code === 1001) why = 'the daemon is stopping';
      else if (ev.code === 1000) why = 'closed by the daemon';
      else if (ev.code === 1006) why = 'no connection';
      else why = 'closed (' + ev.code + ')';
    }
    scheduleRetry(why);
  }

  function scheduleRetry(why) {
    const delay = BACKOFF_S[Math.min(S.backoff, BACKOFF_S.length - 1)];
    S.backoff++;
    S.retryAt = performance.now() + delay * 1000;
    S.retryWhy = why;
    clearTimeout(S.retryTimer);
    S.retryTimer = setTimeout(connect, delay * 1000);
    $('retry-now').hidden = false;
    $('face-overlay').hidden = false;
    setText('face-overlay', 'disconnected');
    updateRetryText();
  }

  function updateRetryText() {
    if (!S.retryAt) return;
    const left = Math.max(0, Math.ceil((S.retryAt - performance.now()) / 1000));
    setState('disconnected', 'disconnected (' + S.retryWhy + '), retrying in ' + left + ' s');
  }

  function reconnectNow() {
    disconnect();
    S.backoff = 0;
    connect();
  }

  // ---- Messages -------------------------------------------------------------------------------

  function onMessage(m) {
    switch (m.type) {
      case 'hello': return onHello(m);
      case 'frame': return onFrame(m);
      case 'end': return onEnd(m);
      case 'style': return onStyleAck(m);
      case 'error':
        if (m.code === 'shutdown') S.closeReason = 'the daemon is stopping';
        else if (S.styleUi.queue.length && STYLE_ERRORS.has(m.code)) onStyleError(m);
        else notice('daemon: ' + (m.code || 'error') + (m.message ? ': ' + m.message : ''));
        return undefined;
      default: return undefined;
    }
  }

  function onHello(m) {
    const st = m.stream || {};
    const prev = S.hello && S.hello.stream ? S.hello.stream : null;
    const restarted = !prev || prev.id !== st.id || prev.epoch !== st.epoch;
    S.hello = m;
    S.backoff = 0;
    S.lastEnd = null;
    setChannels(m.channels && typeof m.channels === 'object' ? m.channels : PROTOCOL_CHANNELS);
    if (restarted) {
      S.lastSeq = -1;
      S.dropped = 0;
      S.offsets = [];
      S.ages = [];
      S.lastAge = NaN;
      S.history = [];
      showNeutral();
      if (S.audio.state === 'playing' || S.audio.state === 'starting') audioStop('the stream restarted; press play again');
      if (prev && prev.id !== st.id) audioReset();
      setMode('');
    }
    const id = String(st.id || '');
    if (id && !S.seen.has(id)) {
      S.seen.add(id);
      const opt = document.createElement('option');
      opt.value = id;
      $('stream-ids').appendChild(opt);
    }
    document.body.dataset.stream = id;
    setText('stream-id', id || '—');
    setText('stream-epoch', st.epoch ? String(st.epoch) : '—');
    setText('stream-source', (st.source || '—') + (st.sample_rate ? ' · ' + st.sample_rate + ' Hz' : ''));
    setText('stream-model', String(m.model || '—'));
    $('stream-model').title = (m.model || '') + (m.daemon ? ' — ' + m.daemon : '');
    setText('latency', Number.isFinite(m.latency_s) ? (m.latency_s * 1000).toFixed(0) + ' ms' : '—');
    if (st.active === false) {
      setState('waiting', 'stream “' + id + '” is not active: waiting for it to start');
      $('face-overlay').hidden = false;
      setText('face-overlay', 'waiting for “' + id + '”');
    } else {
      setState('live', 'live: ' + id + ' (epoch ' + st.epoch + ', ' + (st.source || '?') + ')');
      $('face-overlay').hidden = true;
    }
    updateAudioUi();
    onStyleHello(m, restarted || !prev || prev.id !== st.id);
    S.dirty = true;
  }

  function onEnd(m) {
    S.lastEnd = m;
    if (S.hello && S.hello.stream) S.hello.stream.active = false;
    if (S.audio.state === 'playing' || S.audio.state === 'starting') audioStop('the stream ended');
    const reason = m.reason || 'end';
    setState('waiting', 'stream ' + m.stream + ' ended (' + reason + ', ' + m.frames + ' frames): waiting for the next start');
    $('face-overlay').hidden = false;
    setText('face-overlay', 'stream ended (' + reason + ')');
    setMode('');
    styleForgetRequests();
    updateAudioUi();
    updateStyleUi();
  }

  function onFrame(m) {
    if (!S.names.length) setChannels(PROTOCOL_CHANNELS);
    const now = performance.now();
    const t = num(+m.t);
    const seq = Number.isInteger(m.seq) ? m.seq : S.lastSeq + 1;
    if (S.lastSeq >= 0 && seq > S.lastSeq + 1) S.dropped += seq - S.lastSeq - 1;
    if (S.lastSeq >= 0 && seq <= S.lastSeq) {
      // Only a new epoch restarts seq, and it comes with a hello: start the clocks again anyway.
      S.history = [];
      S.offsets = [];
    }
    S.lastSeq = seq;
    S.framesTotal++;

    // fps over the last second
    S.arrivals.push(now);
    while (S.arrivals.length && S.arrivals[0] < now - 1000) S.arrivals.shift();

    // Frame age: arrival − expected release, the release clock estimated from the fastest frame.
    const off = now / 1000 - t;
    S.offsets.push({ at: now, off });
    while (S.offsets.length && S.offsets[0].at < now - AGE_WINDOW_MS) S.offsets.shift();
    let minOff = Infinity;
    for (const o of S.offsets) if (o.off < minOff) minOff = o.off;
    S.lastAge = off - minOff;
    S.ages.push({ at: now, age: S.lastAge });
    while (S.ages.length && S.ages[0].at < now - 1000) S.ages.shift();

    // Values in the flat channel order of the hello.
    const v = new Float64Array(S.names.length);
    for (const g of S.groups) {
      const arr = Array.isArray(m[g.group]) ? m[g.group] : [];
      for (let i = 0; i < g.names.length; i++) v[g.offset + i] = num(+arr[i]);
    }
    const f = { t, seq, v, mode: typeof m.mode === 'string' ? m.mode : '' };
    S.history.push(f);
    while (S.history.length && S.history[0].t < t - KEEP_S) S.history.shift();

    if (S.audio.state !== 'playing') show(f);
    if (m.style && typeof m.style === 'object') onStyleFrame(m.style);
    else if (S.styleUi.skipped && now >= S.styleUi.quietUntil) styleQuery();
    if (S.hello && S.framesTotal >= 30) document.body.dataset.frames = String(S.framesTotal);
    if (!$('face-overlay').hidden && S.hello) $('face-overlay').hidden = true;
    S.dirty = true;
  }

  function show(f) {
    S.shown = f;
    renderFace(f);
    setMode(f.mode);
  }

  // The neutral frame of protocols.md §1.1 (AUs 0, head 0, gaze (0,0,−1)), shown until frames come.
  function showNeutral() {
    const v = new Float64Array(S.names.length);
    for (const eye of ['gaze_0_z', 'gaze_1_z']) if (S.idx.has(eye)) v[S.idx.get(eye)] = -1;
    S.shown = null;
    renderFace({ t: NaN, seq: -1, v });
  }


  // ---- Mode -----------------------------------------------------------------------------------

  // The conversational mode of the frame shown ("" = none: the indicator shows "—").
  function setMode(mode) {
    const m = Object.prototype.hasOwnProperty.call(MODES, mode) ? mode : '';
    if (m === S.mode && document.body.dataset.mode === m) return;
    S.mode = m;
    document.body.dataset.mode = m;
    $('mode').dataset.mode = m;
    setText('mode-text', m || '—');
  }

  // ---- Style ----------------------------------------------------------------------------------
  //
  // An agent stream's style, set from the sliders with {"type":"style","stream":ID, field: value}
  // on this subscriber connection. The daemon answers each message in order, with the whole style
  // in effect ({"type":"style","style":{…}}) or an error; the sliders show what is in effect (hello,
  // acks, and the style a frame carries where it changed), except the one being dragged and the
  // fields whose values are still on their way.

  function buildStyleCard() {
    for (const f of STYLE_FIELDS) {
      const box = $(f.group === 'expr' ? 'style-expr' : 'style-gain');
      const row = document.createElement('div');
      row.className = 'slider';
      row.title = f.tip;
      const id = 'style-' + f.k;
      const label = document.createElement('label');
      label.htmlFor = id;
      label.textContent = f.name;
      const input = document.createElement('input');
      input.type = 'range';
      input.id = id;
      input.dataset.field = f.k;
      input.min = String(f.min);
      input.max = String(f.max);
      input.step = String(STYLE_STEP);
      input.value = String(f.def);
      input.setAttribute('aria-describedby', id + '-tip');
      const out = document.createElement('output');
      out.id = id + '-value';
      out.htmlFor = id;
      out.setAttribute('aria-hidden', 'true');
      const tip = document.createElement('span');
      tip.id = id + '-tip';
      tip.className = 'visually-hidden';
      tip.textContent = f.tip;
      row.append(label, input, out, tip);
      box.appendChild(row);
      showSliderValue(f, f.def);
      input.addEventListener('input', () => onSlider(f, input, false));
      input.addEventListener('change', () => onSlider(f, input, true));
      input.addEventListener('pointerdown', () => { S.styleUi.held = f.k; });
    }
    const release = () => {
      if (!S.styleUi.held) return;
      S.styleUi.held = '';
      syncSliders();
    };
    window.addEventListener('pointerup', release);
    window.addEventListener('pointercancel', release);
    $('style-reset').addEventListener('click', () => {
      const u = S.styleUi;
      for (const f of STYLE_FIELDS) {
        u.pending[f.k] = f.def;
        const el = $('style-' + f.k);
        el.value = String(f.def);
        showSliderValue(f, f.def);
      }
      styleFlush();
    });
  }

  function styleText(f, x) {
    const s = f2(x);
    return f.min < 0 && x > 0.004 ? '+' + s : s;
  }
  function showSliderValue(f, x) {
    const el = $('style-' + f.k);
    const text = styleText(f, x);
    setText('style-' + f.k + '-value', text);
    if (el.getAttribute('aria-valuetext') !== text) el.setAttribute('aria-valuetext', text);
  }

  function styleStreamId() {
    return S.hello && S.hello.stream ? String(S.hello.stream.id || '') : '';
  }
  function styleIsAgent() {
    const st = S.hello && S.hello.stream;
    return !!st && st.role === 'agent';
  }
  function canStyle() {
    const st = S.hello && S.hello.stream;
    return S.connected && !!S.ws && S.ws.readyState === WebSocket.OPEN && styleIsAgent() && st.active !== false && !S.lastEnd;
  }

  function updateStyleUi() {
    const on = canStyle();
    $('style-fields').disabled = !on;
    $('style-reset').disabled = !on;
    $('style-card').dataset.enabled = on ? 'true' : 'false';
    const st = S.hello && S.hello.stream;
    let note, sub = 'expressivity and gains of an agent stream';
    if (!S.connected || !S.hello) note = 'Style: not connected.';
    else if (S.lastEnd || (st && st.active === false)) note = 'Style: the stream is not active.';
    else if (!styleIsAgent()) {
      note = 'Style: “' + styleStreamId() + '” is not an agent stream (a partner, or conversation disabled): it has no style.';
    } else {
      note = 'Moving a slider sets the style of “' + styleStreamId() + '” (in ≈ 0.3 s + latency).';
      sub = 'agent “' + styleStreamId() + '”' + (st.partner ? ', listening to “' + st.partner + '”' : '');
    }
    setText('style-note', note);
    setText('style-sub', sub);
  }

  // Drops the unsent values and forgets the unanswered messages (a new connection or stream).
  function styleForgetRequests() {
    const u = S.styleUi;
    clearTimeout(u.timer);
    u.timer = 0;
    u.pending = {};
    u.queue = [];
    u.quietUntil = 0;
    u.skipped = false;
  }

  function setStyleError(text) {
    S.styleUi.error = text;
    setText('style-error', text);
    document.body.dataset.styleError = text;
  }

  function onSlider(f, input, released) {
    const x = Number(input.value);
    showSliderValue(f, Number.isFinite(x) ? x : 0);
    const u = S.styleUi;
    if (released && u.held === f.k) u.held = '';
    // A change after the input events of the same value (the release) has nothing new to send.
    const same = u.lastInput.k === f.k && u.lastInput.x === x;
    u.lastInput = released ? { k: '', x: NaN } : { k: f.k, x };
    if (!canStyle() || (released && same)) return;
    // Not clamped here: the slider's range bounds it, the daemon validates (and refuses) the rest.
    u.pending[f.k] = x;
    styleSchedule();
  }

  // Throttle: one message per STYLE_SEND_MS at most, the last value always sent (trailing edge).
  function styleSchedule() {
    const u = S.styleUi;
    if (u.timer) return;
    const wait = Math.max(0, u.lastSend + STYLE_SEND_MS - performance.now());
    if (wait === 0) styleFlush();
    else u.timer = setTimeout(() => { u.timer = 0; styleFlush(); }, wait);
  }

  function styleSend(fields, kind) {
    const id = styleStreamId();
    if (!canStyle() || !id) return false;
    const msg = Object.assign({ type: 'style', stream: id }, fields);
    try {
      S.ws.send(JSON.stringify(msg));
    } catch (e) {
      return false;
    }
    const u = S.styleUi;
    u.queue.push({ kind, fields: Object.keys(fields) });
    const lat = S.hello && Number.isFinite(S.hello.latency_s) ? S.hello.latency_s : 0.5;
    if (kind === 'user') u.quietUntil = performance.now() + (lat + STYLE_QUIET_S) * 1000;
    return true;
  }

  function styleFlush() {
    const u = S.styleUi;
    clearTimeout(u.timer);
    u.timer = 0;
    const fields = u.pending;
    u.pending = {};
    if (!Object.keys(fields).length) return;
    if (styleSend(fields, 'user')) u.lastSend = performance.now();
  }

  // An empty style message changes nothing and is answered with the style in effect.
  function styleQuery() {
    S.styleUi.skipped = false;
    styleSend({}, 'query');
  }

  // The fields a reply must not move: the slider held, values not sent yet, values sent later.
  function styleBusyFields() {
    const u = S.styleUi;
    const busy = new Set(Object.keys(u.pending));
    if (u.held) busy.add(u.held);
    for (const q of u.queue) for (const k of q.fields) busy.add(k);
    return busy;
  }

  // Takes a (partial) style as the one in effect and shows it.
  function applyStyle(style) {
    const next = {};
    for (const f of STYLE_FIELDS) {
      const x = style && Number.isFinite(+style[f.k]) && style[f.k] !== null ? +style[f.k] : (S.style ? S.style[f.k] : f.def);
      next[f.k] = x;
    }
    S.style = next;
    document.body.dataset.style = JSON.stringify(next);
    syncSliders();
  }

  function syncSliders() {
    const busy = styleBusyFields();
    for (const f of STYLE_FIELDS) {
      const el = $('style-' + f.k);
      // The range again (a slider may have been given another one), then the value in effect.
      if (el.min !== String(f.min)) el.min = String(f.min);
      if (el.max !== String(f.max)) el.max = String(f.max);
      if (busy.has(f.k)) continue;
      const x = S.style ? S.style[f.k] : f.def;
      el.value = String(x);
      showSliderValue(f, x);
    }
  }

  function onStyleHello(m, fresh) {
    if (fresh) {
      styleForgetRequests();
      setStyleError('');
    }
    if (styleIsAgent()) {
      if (m.style && typeof m.style === 'object') applyStyle(m.style);
      // The hello tells the style the stream started with: ask for the one in effect now.
      if (canStyle()) styleQuery();
    } else {
      S.style = null;
      delete document.body.dataset.style;
      syncSliders();
    }
    updateStyleUi();
  }

  function onStyleFrame(style) {
    // Within the quiet time after our own message, a frame may carry a style already superseded
    // (released after the latency): keep the acknowledged one, and ask again afterwards.
    if (performance.now() < S.styleUi.quietUntil) {
      S.styleUi.skipped = true;
      return;
    }
    S.styleUi.skipped = false;
    applyStyle(style);
  }

  function onStyleAck(m) {
    const q = S.styleUi.queue.shift();
    if (m.stream && m.stream !== styleStreamId()) return;
    if (q && q.kind === 'user') setStyleError('');
    if (m.style && typeof m.style === 'object') applyStyle(m.style);
  }

  function onStyleError(m) {
    S.styleUi.queue.shift();
    const code = m.code || 'error';
    setStyleError('Refused by the daemon (' + code + '): ' + (m.message || 'no reason given'));
    syncSliders();
  }

  // ---- Face -----------------------------------------------------------------------------------
  //
  // Coordinates: protocols.md §1.2 (OpenFace camera frame: x image-right, y down). The face is drawn
  // as the camera image, mirrored left–right by default (sx = −1): the agent looks and turns to the
  // same side of the screen as the person did in a mirror. Vertical directions are never flipped.

  function renderFace(f) {
    const get = (name) => {
      const i = S.idx.get(name);
      return i === undefined ? 0 : f.v[i];
    };
    const au = (name) => clamp(get(name) / 5, 0, 1);
    const a01 = au('AU01_r'), a02 = au('AU02_r'), a04 = au('AU04_r'), a05 = au('AU05_r'), a06 = au('AU06_r');
    const a07 = au('AU07_r'), a09 = au('AU09_r'), a10 = au('AU10_r'), a12 = au('AU12_r'), a14 = au('AU14_r');
    const a15 = au('AU15_r'), a17 = au('AU17_r'), a20 = au('AU20_r'), a23 = au('AU23_r'), a25 = au('AU25_r');
    const a26 = au('AU26_r');
    const blink = clamp(get('AU45_r') / 3, 0, 1); // AU45_r 3 ≈ closed
    const sx = S.mirror ? -1 : 1;
    const pitch = clamp(get('pose_Rx'), -1.2, 1.2);
    const yaw = clamp(get('pose_Ry'), -1.2, 1.2);
    const roll = clamp(get('pose_Rz'), -1.2, 1.2);

    // Head: R·(0,0,−1) faces (−sin Ry, sin Rx, ·): yaw > 0 turns to image-left, pitch > 0 down;
    // roll > 0 tilts the top to image-right (= SVG rotate(+deg) unmirrored).
    const faceX = -Math.sin(yaw); // camera x of the facing direction
    const faceY = Math.sin(pitch);
    const hx = 200 + sx * faceX * 22;
    const hy = 225 + faceY * 14;
    setAttr('head', 'transform', 'translate(' + f1(hx) + ' ' + f1(hy) + ') rotate(' + f2(sx * roll * 180 / Math.PI) + ')');
    const fx = sx * faceX * 60;
    const fy = faceY * 48;
    setAttr('features', 'transform', 'translate(' + f2(fx) + ' ' + f2(fy) + ')');
    const turn = clamp(fx / 60, -1, 1); // > 0: the face turns towards the screen's right
    setAttr('ear-left', 'cx', f1(-126 + 8 * turn));
    setAttr('ear-left', 'rx', f1(16 + 6 * turn));
    setAttr('ear-right', 'cx', f1(126 + 8 * turn));
    setAttr('ear-right', 'rx', f1(16 - 6 * turn));

    // Jaw drop lowers the chin; AU17 raises the chin boss.
    const jaw = 18 * a26 + 4 * a25;
    setAttr('face-shape', 'd', 'M -128,0 C -128,-100 -72,-165 0,-165 C 72,-165 128,-100 128,0 C 128,' + f1(92 + 0.6 * jaw) +
      ' 70,' + f1(160 + jaw) + ' 0,' + f1(166 + jaw) + ' C -70,' + f1(160 + jaw) + ' -128,' + f1(92 + 0.6 * jaw) + ' -128,0 Z');
    const chinY = 124 + jaw - 9 * a17;
    setAttr('chin', 'd', 'M -16,' + f1(chinY) + ' Q 0,' + f1(chinY + 6 - 3 * a17) + ' 16,' + f1(chinY));
    setAttr('chin', 'opacity', f2(0.15 + 0.7 * a17));

    // Brows: AU01 raises the inner ends, AU02 the outer ends, AU04 lowers and draws them together.
    for (const s of [-1, 1]) {
      const id = s < 0 ? 'brow-left' : 'brow-right';
      const ix = s * (20 - 7 * a04), iy = -58 - 15 * a01 + 11 * a04;
      const ox = s * 86, oy = -56 - 15 * a02 + 3 * a04;
      const mx = s * 53, my = (iy + oy) / 2 - 10 - 5 * a02 + 2 * a04;
      setAttr(id, 'd', 'M ' + f1(ix) + ',' + f1(iy) + ' Q ' + f1(mx) + ',' + f1(my) + ' ' + f1(ox) + ',' + f1(oy));
    }
    setAttr('forehead', 'opacity', f2(clamp(0.9 * Math.max(a01, a02) + 0.3 * Math.min(a01, a02), 0, 0.85)));
    setAttr('glabella', 'opacity', f2(clamp(1.3 * a04, 0, 0.9)));

    // Eyes: AU05 widens, AU07 tightens both lids, AU06 pushes the lower lid up, AU45 closes.
    const openTop = Math.max(2, 11 * (1 + 0.6 * a05 - 0.4 * a07 - 0.15 * a06 - 0.12 * a04));
    const openBot = Math.max(1.5, 6.5 * (1 - 0.45 * a07 - 0.4 * a06));
    const top = lerp(-openTop, 2.5, blink);
    const bot = lerp(openBot, 3, blink);
    const eyeD = 'M -25,0 Q 0,' + f1(2 * top) + ' 25,0 Q 0,' + f1(2 * bot) + ' -25,0 Z';
    // Gaze in the camera frame, per eye (vergence) around gaze_angle; eye-in-head = gaze − facing.
    const ang = (x, z) => Math.atan2(x, -z);
    const e0 = ang(get('gaze_0_x'), get('gaze_0_z') || -1), e1 = ang(get('gaze_1_x'), get('gaze_1_z') || -1);
    const gx = get('gaze_angle_x'), gy = get('gaze_angle_y');
    const meanX = (e0 + e1) / 2;
    for (const s of [-1, 1]) {
      const side = s < 0 ? 'left' : 'right';
      // gaze_0 is the eye at the image's left: the screen's left unmirrored, the right mirrored.
      const eyeIsGaze0 = (s < 0) === (sx > 0);
      const vergence = clamp((eyeIsGaze0 ? e0 : e1) - meanX, -0.15, 0.15);
      const inHeadX = gx + vergence - Math.atan2(faceX, Math.cos(yaw));
      const inHeadY = gy - pitch;
      const px = clamp(sx * inHeadX * 60, -13, 13);
      const py = clamp(inHeadY * 50, -5, 5) + 0.15 * (top + bot);
      setAttr('eye-' + side, 'd', eyeD);
      setAttr('clip-eye-' + side + '-path', 'd', eyeD);
      setAttr('lid-' + side, 'd', 'M -27,0 Q 0,' + f1(2 * top - 1) + ' 27,0');
      setAttr('lower-lid-' + side, 'd', 'M -24,1 Q 0,' + f1(2 * bot + 1) + ' 24,1');
      setAttr('iris-' + side, 'cx', f1(px));
      setAttr('iris-' + side, 'cy', f1(py));
      setAttr('pupil-' + side, 'cx', f1(px));
      setAttr('pupil-' + side, 'cy', f1(py));
      setAttr('glint-' + side, 'cx', f1(px + 3));
      setAttr('glint-' + side, 'cy', f1(py - 3));
      setAttr('cheek-' + side, 'cy', f1(38 - 8 * a06 - 4 * a12));
      setAttr('cheek-' + side, 'ry', f1(13 + 3 * a06));
      setAttr('cheek-' + side, 'opacity', f2(0.12 + 0.5 * a06 + 0.1 * a12));
    }

    // Nose: AU09 wrinkles and lifts it, AU10 lifts the wings a little.
    const lift = 5 * a09 + 2 * a10;
    const flare = 3 * a09;
    setAttr('nose', 'd', 'M -5,-14 Q -9,20 ' + f1(-17 - flare) + ',' + f1(34 - lift) + ' Q -9,' + f1(44 - lift) + ' 0,' +
      f1(41 - lift) + ' Q 9,' + f1(44 - lift) + ' ' + f1(17 + flare) + ',' + f1(34 - lift));
    setAttr('nose-wrinkle', 'opacity', f2(clamp(1.3 * a09 + 0.3 * a10, 0, 0.9)));

    // Mouth (in #mouth-g, origin at the mouth's centre).
    const w = 34 + 9 * a12 + 10 * a20 + 3 * a14 - 8 * a23 - 4 * a26;
    const cy = -11 * a12 + 9 * a15 + 2 * a20 - 1.5 * a14;        // corners: up with AU12, down with AU15
    const iu = -1 - 5 * a10;                                      // inner edge of the upper lip
    let open = 12 * a25 + 30 * a26 + 3 * a10 - 4 * a17 - 5 * a23; // lips part, jaw drop
    open = open < 0.6 ? 0 : open;
    const il = iu + open;                                         // inner edge of the lower lip
    const tu = 7 * (1 - 0.55 * a23) + a17;
    const tl = 9 * (1 - 0.5 * a23) + 3 * a17;
    const ut = iu - tu, lb = il + tl;
    const inner = 'M ' + f1(-w) + ',' + f1(cy) + ' Q 0,' + f1(2 * iu - cy) + ' ' + f1(w) + ',' + f1(cy) +
      ' Q 0,' + f1(2 * il - cy) + ' ' + f1(-w) + ',' + f1(cy) + ' Z';
    const shoulder = ut + 0.35 * (cy - ut);
    const lowC = (8 * lb - 2 * cy) / 6;
    const outer = 'M ' + f1(-w - 2) + ',' + f1(cy) + ' C ' + f1(-0.55 * w) + ',' + f1(shoulder) + ' ' + f1(-0.25 * w) + ',' + f1(ut) +
      ' 0,' + f1(ut + 2.5) + ' C ' + f1(0.25 * w) + ',' + f1(ut) + ' ' + f1(0.55 * w) + ',' + f1(shoulder) + ' ' + f1(w + 2) + ',' + f1(cy) +
      ' C ' + f1(0.6 * w) + ',' + f1(lowC) + ' ' + f1(-0.6 * w) + ',' + f1(lowC) + ' ' + f1(-w - 2) + ',' + f1(cy) + ' Z';
    setAttr('mouth', 'd', outer + ' ' + inner);
    setAttr('mouth-inner', 'd', inner);
    setAttr('clip-mouth-path', 'd', inner);
    setAttr('teeth-upper', 'x', f1(-w + 4));
    setAttr('teeth-upper', 'width', f1(2 * w - 8));
    setAttr('teeth-upper', 'y', f1(Math.min(iu, cy) - 3));
    setAttr('teeth-upper', 'height', f1(Math.abs(iu - cy) + 8));
    setAttr('teeth-lower', 'x', f1(-w + 8));
    setAttr('teeth-lower', 'width', f1(2 * w - 16));
    setAttr('teeth-lower', 'y', f1(il - 4));
    for (const s of [-1, 1]) {
      const side = s < 0 ? 'left' : 'right';
      setAttr('dimple-' + side, 'cx', f1(s * (w + 7)));
      setAttr('dimple-' + side, 'cy', f1(cy - 1));
      setAttr('dimple-' + side, 'opacity', f2(clamp(1.4 * a14, 0, 0.9)));
      setAttr('fold-' + side, 'd', 'M ' + f1(s * 25) + ',' + f1(36 - lift) + ' Q ' + f1(s * (w + 14)) + ',' + f1(56 - 4 * a12) +
        ' ' + f1(s * (w + 9)) + ',' + f1(88 + cy));
      setAttr('fold-' + side, 'opacity', f2(clamp(0.18 + 0.6 * Math.max(a09, a10, a12), 0, 0.85)));
    }
  }

  // ---- Voice in sync (file source) ------------------------------------------------------------
  //
  // GET /v1/audio serves the file source's audio. Frame t is shown while the audio element plays
  // stream time t: the audio starts AUDIO_LEAD_S behind the newest frame (so it is delayed by the
  // latency D, the processing and that lead), frames wait in S.history until the audio clock reaches
  // them. The file loops: stream time = base + currentTime, base += duration at each wrap.

  function audioSource() {
    return S.hello && S.hello.stream ? S.hello.stream.source : '';
  }

  function updateAudioUi() {
    const btn = $('audio-btn');
    if (!btn) return;
    const a = S.audio;
    const src = audioSource();
    let enabled = false, title, label = '▶ Play voice in sync', note;
    if (!S.connected || !S.hello) {
      title = 'Not connected to a stream.';
      note = 'Voice: not connected.';
    } else if (S.hello.stream && S.hello.stream.active === false) {
      title = 'The stream is not active.';
      note = 'Voice: the stream is not active.';
    } else if (src !== 'file') {
      title = 'No voice for a ' + (src || 'live') + ' stream: the face is shown live as the frames arrive.';
      note = 'Voice: none (' + (src || 'live') + ' source): the face is live.';
    } else if (a.state === 'unavailable') {
      title = a.why;
      note = 'Voice unavailable: ' + a.why;
    } else if (a.state === 'loading') {
      title = 'Loading the audio…';
      note = 'Voice: loading /v1/audio…';
    } else if (a.state === 'playing' || a.state === 'starting') {
      enabled = true;
      label = '■ Stop voice';
      title = 'Stop the audio and show the frames live again.';
      note = null; // updated by the audio clock
    } else {
      enabled = true;
      title = 'Play the file source’s audio (GET /v1/audio), delayed so that frame t is shown while the audio is at t (≈ latency + ' +
        AUDIO_LEAD_S + ' s behind the live frames).';
      note = a.why ? 'Voice: ' + a.why + '.' : 'Voice: available (file source).';
    }
    btn.disabled = !enabled;
    btn.title = title;
    if (btn.textContent !== label) btn.textContent = label;
    document.body.dataset.audio = a.state;
    if (note !== null) setText('audio-status', note);
  }

  async function audioToggle() {
    const a = S.audio;
    if (a.state === 'playing' || a.state === 'starting') {
      audioStop('stopped');
      return;
    }
    if (audioSource() !== 'file') return;
    if (!a.el) {
      a.state = 'loading';
      updateAudioUi();
      let blob;
      try {
        const r = await fetch('/v1/audio', { cache: 'no-store', headers: token ? { Authorization: 'Bearer ' + token } : {} });
        if (!r.ok) {
          a.state = 'unavailable';
          a.why = 'GET /v1/audio answered ' + r.status + (r.status === 404 ? ': this daemon does not serve the source’s audio' : '');
          updateAudioUi();
          return;
        }
        blob = await r.blob();
      } catch (e) {
        a.state = 'unavailable';
        a.why = 'GET /v1/audio failed';
        updateAudioUi();
        return;
      }
      const el = new Audio();
      el.preload = 'auto';
      el.loop = true;
      a.url = URL.createObjectURL(blob);
      const ok = await new Promise((resolve) => {
        el.addEventListener('loadedmetadata', () => resolve(true), { once: true });
        el.addEventListener('error', () => resolve(false), { once: true });
        el.src = a.url;
      });
      if (!ok || !(el.duration > 0)) {
        a.state = 'unavailable';
        a.why = 'the browser cannot decode /v1/audio';
        URL.revokeObjectURL(a.url);
        a.url = '';
        updateAudioUi();
        return;
      }
      a.el = el;
      a.state = 'ready';
    }
    audioStart();
  }

  function newestT() {
    return S.history.length ? S.history[S.history.length - 1].t : NaN;
  }

  // Seeks the audio to AUDIO_LEAD_S behind the newest frame.
  function audioSeek() {
    const a = S.audio;
    const dur = a.el.duration;
    const target = Math.max(0, newestT() - AUDIO_LEAD_S);
    const ct = Number.isFinite(dur) && dur > 0 ? mod(target, dur) : target;
    a.base = target - ct;
    a.el.currentTime = ct;
    a.lastCT = ct;
  }

  function audioStart() {
    const a = S.audio;
    if (!a.el) return;
    if (!S.history.length) {
      a.why = 'no frames yet';
      a.state = 'ready';
      updateAudioUi();
      return;
    }
    audioSeek();
    a.resyncs = 0;
    a.state = 'starting';
    updateAudioUi();
    a.el.play().then(() => {
      if (a.state === 'starting') a.state = 'playing';
      a.settleAt = performance.now() + 400; // then take back the time the start took
      updateAudioUi();
    }, (e) => {
      a.state = 'ready';
      a.why = 'the browser did not play it (' + (e && e.name ? e.name : 'refused') + ')';
      updateAudioUi();
    });
  }

  function audioStop(why) {
    const a = S.audio;
    if (a.el) a.el.pause();
    if (a.el) a.state = 'ready';
    a.why = why || '';
    if (S.history.length) show(S.history[S.history.length - 1]);
    updateAudioUi();
  }

  // Forgets the audio (another daemon or stream may serve another file).
  function audioReset() {
    const a = S.audio;
    if (a.el) {
      a.el.pause();
      a.el.removeAttribute('src');
    }
    if (a.url) URL.revokeObjectURL(a.url);
    S.audio = { state: 'none', why: '', el: null, url: '', base: 0, lastCT: 0, resyncs: 0, settleAt: 0 };
    updateAudioUi();
  }

  // Per animation frame while the voice plays: the frame whose interval [t − ½/fps, t + ½/fps)
  // holds the audio clock.
  function audioTick() {
    const a = S.audio;
    const el = a.el;
    const dur = el.duration;
    const ct = el.currentTime;
    if (Number.isFinite(dur) && ct + dur / 2 < a.lastCT) a.base += dur; // looped
    a.lastCT = ct;
    const clock = a.base + ct;
    const h = S.history;
    if (!h.length) return;
    const half = 0.5 / (S.hello && S.hello.fps > 0 ? S.hello.fps : 30);
    const newest = h[h.length - 1].t;
    if (a.settleAt && performance.now() > a.settleAt) {
      a.settleAt = 0;
      if (newest - clock > AUDIO_LEAD_S + 0.1) {
        audioSeek();
        return;
      }
    }
    if (newest < clock - 0.5 || clock < h[0].t - 0.5) {
      // Frames late (audio ahead) or audio far behind (e.g. a paused tab): play from the frames again.
      a.resyncs++;
      audioSeek();
      return;
    }
    let lo = 0, hi = h.length - 1, best = -1;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      if (h[mid].t - half <= clock) { best = mid; lo = mid + 1; } else hi = mid - 1;
    }
    if (best >= 0 && h[best] !== S.shown) {
      show(h[best]);
      S.dirty = true;
    }
    setText('audio-status', 'Voice: audio at ' + clock.toFixed(2) + ' s, face frame t ' + (S.shown ? S.shown.t.toFixed(2) : '—') +
      ' s, ' + Math.max(0, newest - clock).toFixed(2) + ' s of frames buffered' + (a.resyncs ? ', ' + a.resyncs + ' resync(s)' : ''));
  }

  // ---- Curves ---------------------------------------------------------------------------------

  function readTheme() {
    const cs = getComputedStyle(document.documentElement);
    const dark = window.matchMedia && window.matchMedia('(prefers-color-scheme: dark)').matches;
    S.theme = {
      fg: cs.getPropertyValue('--fg').trim() || '#1f2328',
      muted: cs.getPropertyValue('--muted').trim() || '#5b636e',
      grid: cs.getPropertyValue('--grid').trim() || '#e6e8eb',
      lane: cs.getPropertyValue('--lane').trim() || '#f8f9fa',
      card: cs.getPropertyValue('--card').trim() || '#ffffff',
      accent: cs.getPropertyValue('--accent').trim() || '#2f6feb',
      palette: dark ? PALETTE_DARK : PALETTE_LIGHT,
    };
  }

  function laneRange(name, values) {
    if (name.startsWith('AU')) return [0, 5];
    let lo = Infinity, hi = -Infinity;
    for (const x of values) { if (x < lo) lo = x; if (x > hi) hi = x; }
    if (!Number.isFinite(lo)) return [-0.2, 0.2];
    if (name.endsWith('_z')) {
      const span = Math.max(0.05, hi - lo);
      const c = (hi + lo) / 2;
      return [c - span * 0.6, c + span * 0.6];
    }
    const r = Math.max(0.2, Math.ceil(Math.max(Math.abs(lo), Math.abs(hi)) * 10) / 10);
    return [-r, r];
  }

  function drawCurves() {
    S.dirty = false;
    const c = $('curves');
    if (!c) return;
    const W = c.clientWidth, H = c.clientHeight;
    if (!W || !H) return;
    const dpr = window.devicePixelRatio || 1;
    if (c.width !== Math.round(W * dpr) || c.height !== Math.round(H * dpr)) {
      c.width = Math.round(W * dpr);
      c.height = Math.round(H * dpr);
    }
    if (!S.theme) readTheme();
    const th = S.theme;
    const ctx = c.getContext('2d');
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, W, H);
    ctx.font = '12px system-ui, "DejaVu Sans", sans-serif';
    ctx.textBaseline = 'middle';
    const sel = S.selected.filter((n) => S.idx.has(n));
    if (!sel.length) {
      ctx.fillStyle = th.muted;
      ctx.fillText(S.names.length ? 'No channel chosen: use “Choose channels”.' : 'Waiting for frames…', 16, H / 2);
      return;
    }
    const labelW = 176, axisH = 20, x0 = labelW, x1 = W - 12;
    const laneH = (H - axisH) / sel.length;
    const h = S.history;
    const tEnd = h.length ? h[h.length - 1].t : HISTORY_S;
    const tStart = tEnd - HISTORY_S;
    const X = (t) => x0 + ((t - tStart) / HISTORY_S) * (x1 - x0);
    let first = 0;
    while (first < h.length && h[first].t < tStart) first++;

    // time grid every 2 s of stream time (it scrolls with the stream)
    ctx.strokeStyle = th.grid;
    ctx.lineWidth = 1;
    ctx.fillStyle = th.muted;
    ctx.textAlign = 'center';
    for (let g = Math.max(0, Math.ceil(tStart / 2) * 2); g <= tEnd; g += 2) {
      const x = Math.round(X(g)) + 0.5;
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, H - axisH);
      ctx.stroke();
      if (x < x1 - 12) ctx.fillText(g.toFixed(0) + ' s', x, H - axisH / 2);
    }
    ctx.textAlign = 'left';

    sel.forEach((name, li) => {
      const i = S.idx.get(name);
      const y0 = li * laneH, y1 = y0 + laneH;
      const values = [];
      for (let k = first; k < h.length; k++) values.push(h[k].v[i]);
      const [lo, hi] = laneRange(name, values);
      const Y = (x) => y1 - 4 - ((clamp(x, lo, hi) - lo) / (hi - lo)) * (laneH - 8);
      const colour = th.palette[li % th.palette.length];
      // lane separator, zero line
      ctx.strokeStyle = th.grid;
      ctx.beginPath();
      ctx.moveTo(0, Math.round(y1) + 0.5);
      ctx.lineTo(W, Math.round(y1) + 0.5);
      ctx.stroke();
      if (lo < 0 && hi > 0) {
        ctx.setLineDash([3, 3]);
        ctx.beginPath();
        ctx.moveTo(x0, Math.round(Y(0)) + 0.5);
        ctx.lineTo(x1, Math.round(Y(0)) + 0.5);
        ctx.stroke();
        ctx.setLineDash([]);
      }
      // curve
      ctx.strokeStyle = colour;
      ctx.lineWidth = 1.8;
      ctx.beginPath();
      for (let k = first; k < h.length; k++) {
        const x = X(h[k].t), y = Y(h[k].v[i]);
        if (k === first) ctx.moveTo(x, y); else ctx.lineTo(x, y);
      }
      ctx.stroke();
      ctx.lineWidth = 1;
      // label: name, meaning, value, range
      const cur = S.shown ? S.shown.v[i] : NaN;
      const big = laneH >= 44;
      const cyl = y0 + laneH / 2;
      ctx.fillStyle = colour;
      ctx.fillRect(8, cyl - (big ? 14 : 5), 4, big ? 28 : 10);
      ctx.fillStyle = th.fg;
      ctx.font = '600 13px system-ui, "DejaVu Sans", sans-serif';
      ctx.fillText(shortName(name), 18, big ? cyl - 8 : cyl);
      ctx.font = '12px system-ui, "DejaVu Sans", sans-serif';
      const valText = Number.isFinite(cur) ? (name.startsWith('AU') ? cur.toFixed(2) : cur.toFixed(3)) : '—';
      ctx.textAlign = 'right';
      ctx.fillText(valText, labelW - 10, big ? cyl - 8 : cyl);
      ctx.textAlign = 'left';
      if (big) {
        ctx.fillStyle = th.muted;
        ctx.fillText(DESCRIPTIONS[name] || '', 18, cyl + 9);
        ctx.textAlign = 'right';
        ctx.fillText(fixed(hi, name.startsWith('AU') ? 0 : 1), x1 - 2, y0 + 8);
        ctx.textAlign = 'left';
      }
    });
    // the frame shown (behind the newest one while the voice plays)
    if (S.shown && S.audio.state === 'playing' && S.shown.t >= tStart) {
      const x = Math.round(X(S.shown.t)) + 0.5;
      ctx.strokeStyle = th.accent;
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      ctx.moveTo(x, 0);
      ctx.lineTo(x, H - axisH);
      ctx.stroke();
    }
  }

  // ---- Numbers (4 Hz) -------------------------------------------------------------------------

  function updateStats() {
    const now = performance.now();
    while (S.arrivals.length && S.arrivals[0] < now - 1000) S.arrivals.shift();
    while (S.ages.length && S.ages[0].at < now - 1000) S.ages.shift();
    const live = S.connected && S.hello;
    setText('fps', live ? String(S.arrivals.length) : '—');
    if (live && S.ages.length) {
      let mx = 0;
      for (const a of S.ages) if (a.age > mx) mx = a.age;
      setText('age', (S.lastAge * 1000).toFixed(0) + ' / ' + (mx * 1000).toFixed(0) + ' ms');
    } else setText('age', '—');
    setText('dropped', S.hello ? String(S.dropped) : '—');
    setText('frames', String(S.framesTotal));
    setText('stream-t', S.shown ? S.shown.t.toFixed(2) + ' s · ' + S.shown.seq : '—');
    if (!S.connected) updateRetryText();
  }

  // ---- Wiring ---------------------------------------------------------------------------------

  function loop() {
    try {
      if (S.audio.state === 'playing' && S.audio.el) audioTick();
      if (S.dirty) drawCurves();
    } catch (e) {
      notice('drawing failed: ' + (e && e.message ? e.message : e));
    }
    requestAnimationFrame(loop);
  }

  function init() {
    $('stream-input').value = S.target;
    $('stream-form').addEventListener('submit', (ev) => {
      ev.preventDefault();
      const v = $('stream-input').value.trim() || 'auto';
      if (!validStream(v)) {
        notice('A stream is “auto” or an id of 1–32 characters A–Z a–z 0–9 _ . -');
        return;
      }
      S.target = v;
      const p = new URLSearchParams(location.search);
      if (v === 'auto') p.delete('stream'); else p.set('stream', v);
      const qs = p.toString();
      history.replaceState(null, '', location.pathname + (qs ? '?' + qs : ''));
      audioReset();
      reconnectNow();
    });
    $('retry-now').addEventListener('click', reconnectNow);
    $('mirror').addEventListener('change', (ev) => {
      S.mirror = ev.target.checked;
      if (S.shown) renderFace(S.shown);
    });
    $('audio-btn').addEventListener('click', () => { audioToggle(); });
    $('picker-defaults').addEventListener('click', () => {
      S.selected = DEFAULT_CHANNELS.slice();
      storageSet(STORAGE_KEY, JSON.stringify(S.selected));
      buildPicker();
      S.dirty = true;
    });
    document.addEventListener('keydown', (ev) => {
      if (ev.key === 'Escape') $('picker').open = false;
    });
    if (window.matchMedia) {
      const mq = window.matchMedia('(prefers-color-scheme: dark)');
      const onTheme = () => { readTheme(); S.dirty = true; };
      if (mq.addEventListener) mq.addEventListener('change', onTheme);
    }
    window.addEventListener('resize', () => { S.dirty = true; });
    setChannels(PROTOCOL_CHANNELS);
    buildStyleCard();
    setMode('');
    updateAudioUi();
    updateStyleUi();
    setInterval(updateStats, 250);
    requestAnimationFrame(loop);
    connect();
  }

  if (document.readyState === 'loading') document.addEventListener('DOMContentLoaded', init);
  else init();
})();

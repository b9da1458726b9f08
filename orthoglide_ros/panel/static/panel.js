// The operator panel: a view of the suite and a remote for its services (docs/panel.md).
// No machine logic here: every command goes to the panel server, which hands it to the node
// that owns it; the node's answer (or refusal) is shown as it comes back.

const $ = (id) => document.getElementById(id);
const token = new URLSearchParams(location.search).get('token');
const wsUrl = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws` +
  (token ? `?token=${encodeURIComponent(token)}` : '');

let socket = null;
let machine = null;
let nextId = 1;
let hasControl = false;
const history = { measured: [], commanded: [] };   // plot samples [t, v(3)] / [t, v(3), a(3)]
const toolPath = [];                               // measured tool points for the 3D view (m)
let programPath = [];                              // the loaded program's preview (m)
let view = { yaw: -0.7, pitch: 0.45 };

function send(cmd, args = {}) {
  if (!socket || socket.readyState !== WebSocket.OPEN) return;
  socket.send(JSON.stringify({ id: nextId++, cmd, ...args }));
}

function fmt(value, scale = 1e3, digits = 3) {
  return value === null || value === undefined ? '—' : (value * scale).toFixed(digits);
}

// --- connection ---------------------------------------------------------------------------
function connect() {
  socket = new WebSocket(wsUrl);
  // 'connected' once the server's hello has told this page who holds control (not at the
  // socket's open): until then the page cannot know whether it may take control.
  socket.onclose = () => {
    $('connection').textContent = 'disconnected'; $('connection').className = 'badge bad';
    setControl(false, true);
    releaseJog();
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    if (message.type === 'hello') hello(message);
    else if (message.type === 'state') update(message);
    else if (message.type === 'reply') reply(message);
    else if (message.type === 'program') showProgram(message);
  };
}

function hello(message) {
  machine = message.machine;
  setControl(message.control, message.controlled);
  $('connection').textContent = 'connected'; $('connection').className = 'badge good';
  const select = $('jog-step');
  select.innerHTML = '';
  for (const step of machine.jog_steps) {
    const option = document.createElement('option');
    option.value = step; option.textContent = `${+(step * 1e3).toFixed(3)} mm`;
    select.appendChild(option);
  }
  select.value = machine.jog_steps[2];
  $('jog-speed').max = Math.round(machine.jog_max_speed * 1e3);
  $('psi-band').textContent = `[${machine.psi_band[0].toFixed(3)}, ${machine.psi_band[1].toFixed(3)}]`;
}

// control: this page holds control; controlled: some page does (this one or another), so
// that "Take control" is only offered when control is free.
function setControl(control, controlled) {
  hasControl = control;
  document.body.classList.toggle('read-only', !control);
  $('control-state').textContent = control ? 'in control' : 'read-only';
  $('control-state').className = control ? 'badge good' : 'badge';
  $('take-control').hidden = control;
  $('take-control').disabled = controlled && !control;
  $('release-control').hidden = !control;
}

function reply(message) {
  if (message.cmd === 'jog' && message.ok) return;
  $('last-reply').textContent = `${message.cmd}: ${message.ok ? 'ok' : 'refused'}${message.message ? ' — ' + message.message : ''}`;
  $('last-reply').className = message.ok ? '' : 'alarm';
}

// --- the live view ------------------------------------------------------------------------
function update(state) {
  setControl(state.control, state.controlled);
  const dro = state.dro;
  for (let i = 0; i < 3; i++) {
    $(`work-${i}`).textContent = fmt(dro.work && dro.work[i]);
    $(`tool-${i}`).textContent = fmt(dro.tool && dro.tool[i]);
    $(`rho-${i}`).textContent = fmt(dro.actuators && dro.actuators[i]);
    $(`vel-${i}`).textContent = fmt(dro.velocities && dro.velocities[i], 1e3, 2);
  }
  $('to-go').textContent = fmt(dro.to_go);
  $('remaining').textContent = dro.remaining_time === null ? '—' : dro.remaining_time.toFixed(1);
  $('psi').textContent = dro.psi ? `${dro.psi[1].toFixed(3)} … ${dro.psi[0].toFixed(3)}` : '—';
  $('kappa').textContent = dro.kappa === null ? '—' : dro.kappa.toFixed(3);
  $('speed-scale').textContent = dro.speed_scale === null ? '—' : dro.speed_scale.toFixed(3);
  for (const node of ['driver', 'guard', 'trajectory']) {
    const cell = $(`state-${node}`);
    const alarm = ['fault', 'quick_stop', 'halted', 'refused'].includes(dro.states[node]);
    cell.textContent = dro.states[node] + (alarm && dro.reasons[node] ? ` (${dro.reasons[node]})` : '');
    cell.className = alarm ? 'alarm' : '';
  }
  $('homed').textContent = dro.homed ? 'yes' : 'no';
  if (dro.tool) {
    const last = toolPath[toolPath.length - 1];
    if (!last || Math.hypot(last[0] - dro.tool[0], last[1] - dro.tool[1], last[2] - dro.tool[2]) > 2e-4) {
      toolPath.push(dro.tool);
      if (toolPath.length > 3000) toolPath.shift();
    }
  }
  showEvents(state.events);
  if (state.program) showProgramStatus(state.program);
  for (const key of ['measured', 'commanded']) {
    history[key].push(...state.plot[key]);
    const horizon = history[key].length ? history[key][history[key].length - 1][0] - 10 : 0;
    while (history[key].length && history[key][0][0] < horizon) history[key].shift();
  }
  drawPlot();
  draw3d(dro.tool);
}

function showEvents(events) {
  const list = $('events');
  list.innerHTML = '';
  for (const event of events) {
    const item = document.createElement('li');
    item.className = event.level;
    const when = new Date(event.time * 1000).toLocaleTimeString();
    item.textContent = `${when} ${event.source}: ${event.text}`;
    list.appendChild(item);
  }
}

// --- programs: the trajectory node interprets, checks and runs them ---------------------
let program = { name: '', lines: [] };

function showProgram(message) {
  program = message;
  const list = $('program-lines');
  list.innerHTML = '';
  message.lines.forEach((text) => {
    const item = document.createElement('li');
    item.textContent = text;
    list.appendChild(item);
  });
  programPath = message.preview;
  $('view3d').dataset.previewPoints = programPath.length;
}

function showProgramStatus(status) {
  if (!status.state) return;
  const items = $('program-lines').children;
  const line = +status.line || 0;
  // A refusal names the offending line as name:line: reason (LinuxCNC wording).
  const offending = status.state === 'refused' ? +((status.reason || '').match(/^[^:]*:(\d+):/) || [0, 0])[1] : 0;
  for (let i = 0; i < items.length; i++) {
    items[i].classList.toggle('current', i + 1 === line && status.state !== 'refused');
    items[i].classList.toggle('offending', i + 1 === offending);
  }
  const current = items[(offending || line) - 1];
  if (current && (status.state === 'running' || offending)) {
    // Scroll the list only, never the page (a moving page would move the buttons).
    const list = $('program-lines');
    list.scrollTop = current.offsetTop - list.offsetTop - list.clientHeight / 2;
  }
  const check = $('program-check');
  if (status.state === 'refused') {
    check.textContent = `not runnable: ${status.reason}`; check.className = 'alarm';
  } else if (status.loaded) {
    check.textContent = `${status.loaded}: runnable, about ${(+status.estimate).toFixed(1)} s` +
      (status.warning ? ` (${status.warning})` : ''); check.className = '';
  }
  $('program-progress').value = +status.progress || 0;
  $('program-time').textContent = `${status.state}` + (status.line && line ? `, line ${line}` : '') +
    (status.remaining ? `, ${(+status.remaining).toFixed(1)} s left` : '') +
    (status.reason && status.state !== 'refused' ? ` (${status.reason})` : '');
  $('single-block').checked = status.single_block === 'true';
  $('optional-stop').checked = status.optional_stop === 'true';
}

// --- plot: actuator velocity and acceleration against the limits -------------------------
const COLOURS = ['#dc2626', '#16a34a', '#2563eb'];

function drawPlot() {
  const canvas = $('plot');
  const g = canvas.getContext('2d');
  g.clearRect(0, 0, canvas.width, canvas.height);
  if (!machine) return;
  const half = canvas.height / 2;
  const now = Math.max(...['measured', 'commanded'].map((k) => history[k].length ? history[k][history[k].length - 1][0] : 0));
  const x = (t) => canvas.width - (now - t) / 10 * canvas.width;
  const panel = (top, limits, samples, label) => {
    const limit = Math.min(...limits) * 1.25;
    const y = (v) => top + half / 2 - v / limit * (half / 2 - 6);
    g.strokeStyle = '#999'; g.setLineDash([5, 4]); g.beginPath();
    for (const sign of [1, -1]) { g.moveTo(0, y(sign * Math.min(...limits))); g.lineTo(canvas.width, y(sign * Math.min(...limits))); }
    g.stroke(); g.setLineDash([]);
    g.fillStyle = '#333'; g.fillText(label, 4, top + 12);
    for (const [series, dash] of samples) {
      for (let axis = 0; axis < 3; axis++) {
        g.strokeStyle = COLOURS[axis]; g.setLineDash(dash); g.beginPath();
        series.forEach(([t, v], i) => (i ? g.lineTo(x(t), y(v[axis])) : g.moveTo(x(t), y(v[axis]))));
        g.stroke();
      }
    }
    g.setLineDash([]);
  };
  const commandedV = history.commanded.map(([t, v]) => [t, v]);
  const commandedA = history.commanded.map(([t, , a]) => [t, a]);
  panel(0, machine.max_velocity, [[history.measured, []], [commandedV, [2, 2]]],
        `velocity (±${Math.min(...machine.max_velocity).toFixed(2)} m/s); solid measured, dotted commanded`);
  panel(half, machine.max_acceleration, [[commandedA, []]],
        `commanded acceleration (±${Math.min(...machine.max_acceleration).toFixed(1)} m/s²)`);
}

// --- 3D view: the workspace cube, the tool and its path, the program's preview ------------
function project(p) {
  const [cy, sy, cp, sp] = [Math.cos(view.yaw), Math.sin(view.yaw), Math.cos(view.pitch), Math.sin(view.pitch)];
  const x1 = cy * p[0] - sy * p[1];
  const y1 = sy * p[0] + cy * p[1];
  return [x1, cp * p[2] - sp * y1];
}

function draw3d(tool) {
  const canvas = $('view3d');
  const g = canvas.getContext('2d');
  g.clearRect(0, 0, canvas.width, canvas.height);
  if (!machine) return;
  const [a, b] = machine.cube;
  const scale = Math.min(canvas.width, canvas.height) / ((b - a) * 1.5);
  const screen = (p) => { const [u, v] = project(p); return [canvas.width / 2 + u * scale, canvas.height / 2 - v * scale]; };
  const line = (points, colour, width = 1) => {
    if (points.length < 2) return;
    g.strokeStyle = colour; g.lineWidth = width; g.beginPath();
    points.forEach((p, i) => { const [u, v] = screen(p); i ? g.lineTo(u, v) : g.moveTo(u, v); });
    g.stroke(); g.lineWidth = 1;
  };
  const corners = [];
  for (const x of [a, b]) for (const y of [a, b]) for (const z of [a, b]) corners.push([x, y, z]);
  for (let i = 0; i < 8; i++) for (let j = i + 1; j < 8; j++) {
    const differ = [0, 1, 2].filter((k) => corners[i][k] !== corners[j][k]).length;
    if (differ === 1) line([corners[i], corners[j]], '#9ca3af');
  }
  const axisLength = (b - a) * 0.3;
  ['#dc2626', '#16a34a', '#2563eb'].forEach((colour, k) => {
    const end = [0, 0, 0]; end[k] = axisLength; line([[0, 0, 0], end], colour, 2);
  });
  line(programPath, '#7c3aed', 1);
  line(toolPath, '#f59e0b', 2);
  if (tool) { const [u, v] = screen(tool); g.fillStyle = '#111'; g.beginPath(); g.arc(u, v, 4, 0, 2 * Math.PI); g.fill(); }
}

function dragToTurn() {
  const canvas = $('view3d');
  let last = null;
  canvas.addEventListener('pointerdown', (e) => { last = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointermove', (e) => {
    if (!last) return;
    view.yaw += (e.clientX - last[0]) * 0.01;
    view.pitch = Math.max(-1.5, Math.min(1.5, view.pitch + (e.clientY - last[1]) * 0.01));
    last = [e.clientX, e.clientY];
    draw3d(null);
  });
  canvas.addEventListener('pointerup', () => { last = null; });
}

// --- jog: continuous while held (deadman), or one step per press --------------------------
let heldJog = null;

function jogMode() { return document.querySelector('input[name="jog-mode"]:checked').value; }

function pressJog(button) {
  const axis = +button.dataset.axis, dir = +button.dataset.dir;
  if (jogMode() === 'step') {
    send('jog_step', { axis, step: dir * +$('jog-step').value });
    return;
  }
  const direction = [0, 0, 0]; direction[axis] = dir;
  const speed = +$('jog-speed').value * 1e-3;
  releaseJog();
  button.classList.add('held');
  send('jog', { direction, speed });
  heldJog = { button, timer: setInterval(() => send('jog', { direction, speed }), machine.jog_repeat * 1000) };
}

function releaseJog() {
  if (!heldJog) return;
  clearInterval(heldJog.timer);
  heldJog.button.classList.remove('held');
  heldJog = null;
  send('jog_stop');
}

function wireJog() {
  for (const button of document.querySelectorAll('button.jog')) {
    button.addEventListener('pointerdown', (e) => { button.setPointerCapture(e.pointerId); pressJog(button); });
    for (const ev of ['pointerup', 'pointercancel', 'lostpointercapture']) button.addEventListener(ev, releaseJog);
  }
  window.addEventListener('blur', releaseJog);
  document.addEventListener('visibilitychange', () => { if (document.hidden) releaseJog(); });
  const speed = $('jog-speed');
  const show = () => { $('jog-speed-value').textContent = speed.value; };
  speed.addEventListener('input', show); show();
}

// --- buttons ------------------------------------------------------------------------------
function wireButtons() {
  $('quick-stop').addEventListener('click', () => { releaseJog(); send('quick_stop'); });
  $('take-control').addEventListener('click', () => send('take_control'));
  $('release-control').addEventListener('click', () => send('release_control'));
  for (const button of document.querySelectorAll('button[data-cmd]')) {
    button.addEventListener('click', () => send(button.dataset.cmd));
  }
  $('program-file').addEventListener('change', async (e) => {
    const file = e.target.files[0];
    if (file) send('program_load', { name: file.name, text: await file.text() });
  });
  for (const [input, label, cmd] of [['feed-override', 'feed-value', 'feed_override'], ['rapid-override', 'rapid-value', 'rapid_override']]) {
    $(input).addEventListener('input', () => { $(label).textContent = $(input).value; });
    $(input).addEventListener('change', () => send(cmd, { value: +$(input).value / 100 }));
  }
  for (const [input, cmd] of [['single-block', 'single_block'], ['optional-stop', 'optional_stop']]) {
    $(input).addEventListener('change', () => send(cmd, { value: $(input).checked }));
  }
  $('mdi-send').addEventListener('click', () => send('mdi', { line: $('mdi').value }));
}

wireButtons();
wireJog();
dragToTurn();
setControl(false, true);      // nothing to take before the server has said who holds control
connect();

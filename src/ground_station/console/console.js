// The operator console page: draws the state the server broadcasts and sends the commands.
// No library: plain DOM and SVG. The server holds the state; this page only shows it.
'use strict';

const SVG = 'http://www.w3.org/2000/svg';
const PX_PER_M = 26;
const MARGIN = 18;
const PALETTE = ['#1565c0', '#6a1b9a', '#00838f', '#ef6c00', '#2e7d32', '#ad1457',
                 '#4e342e', '#283593', '#9e9d24', '#00695c'];
let state = null;
let socket = null;
let patternsShown = '';

function $(id) { return document.getElementById(id); }

function el(tag, attrs, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

function fmt(value, digits) {
  return (value === null || value === undefined || !isFinite(value)) ? '-' :
    Number(value).toFixed(digits);
}

function clock(seconds) {
  const d = new Date(seconds * 1000);
  return d.toTimeString().slice(0, 8);
}

// ---- the views ---------------------------------------------------------------------------
// a view maps two world axes (indices into [x, y, z]) onto the SVG, the second one upwards
function makeView(svg, room, ax, ay) {
  const lo = [room[0], room[2], room[4]], hi = [room[1], room[3], room[5]];
  const w = (hi[ax] - lo[ax]) * PX_PER_M, h = (hi[ay] - lo[ay]) * PX_PER_M;
  svg.setAttribute('width', w + 2 * MARGIN);
  svg.setAttribute('height', h + 2 * MARGIN);
  const view = {
    svg, ax, ay, lo, hi,
    u: p => MARGIN + (p[ax] - lo[ax]) * PX_PER_M,
    v: p => MARGIN + (hi[ay] - p[ay]) * PX_PER_M,
  };
  svg.replaceChildren();
  const grid = el('g', {stroke: '#e3e6ee', 'stroke-width': 1});
  for (let a = Math.ceil(lo[ax]); a <= hi[ax]; a++) {
    const x = MARGIN + (a - lo[ax]) * PX_PER_M;
    grid.append(el('line', {x1: x, x2: x, y1: MARGIN, y2: MARGIN + h}));
  }
  for (let b = Math.ceil(lo[ay]); b <= hi[ay]; b++) {
    const y = MARGIN + (hi[ay] - b) * PX_PER_M;
    grid.append(el('line', {x1: MARGIN, x2: MARGIN + w, y1: y, y2: y}));
  }
  svg.append(grid);
  svg.append(el('rect', {x: MARGIN, y: MARGIN, width: w, height: h, fill: 'none',
                         stroke: '#445', 'stroke-width': 2}));
  const names = 'xyz';
  svg.append(el('text', {x: MARGIN + w - 4, y: MARGIN + h + 14, 'text-anchor': 'end',
                         'font-size': 11, fill: '#556'}, `${names[ax]} ${hi[ax]} m`));
  svg.append(el('text', {x: 2, y: MARGIN - 5, 'font-size': 11, fill: '#556'},
                `${names[ay]} ${hi[ay]} m`));
  view.layer = el('g', {});
  svg.append(view.layer);
  return view;
}

let views = null;
let roomKey = '';

function droneColour(row, held) {
  if (!row || row.healthy === null || row.healthy === undefined) return '#9e9e9e';
  if (!row.healthy) return '#d32f2f';
  if (held) return '#fb8c00';
  return '#43a047';
}

function drawView(view, s) {
  const layer = el('g', {});
  const team = s.team, r = team.radius, hh = team.half_height;
  const rows = (s.status && s.status.drones) || [];
  const byName = Object.fromEntries(rows.map(row => [row.drone, row]));
  const plan = s.plan, goals = s.goals;
  const held = s.status && s.status.pattern && s.status.pattern.held;
  team.drones.forEach((name, i) => {
    const colour = PALETTE[i % PALETTE.length];
    const path = plan && plan.paths && plan.paths[name];
    if (path && path.length) {
      layer.append(el('polyline', {
        points: path.map(p => `${view.u(p).toFixed(1)},${view.v(p).toFixed(1)}`).join(' '),
        fill: 'none', stroke: colour, 'stroke-width': 1.5, 'stroke-dasharray': '5 3',
        class: 'path', 'data-drone': name}));
    }
    const goal = goals && goals.goals && goals.goals[name];
    if (goal) {
      const gx = view.u(goal), gy = view.v(goal);
      layer.append(el('path', {d: `M${gx - 5},${gy - 5}L${gx + 5},${gy + 5}M${gx - 5},${gy + 5}` +
                                  `L${gx + 5},${gy - 5}`,
                               stroke: colour, 'stroke-width': 2, class: 'goal',
                               'data-drone': name}));
    }
  });
  team.drones.forEach((name, i) => {
    const row = byName[name];
    if (!row || !row.position) return;
    const p = row.position, x = view.u(p), y = view.v(p);
    const fill = droneColour(row, held);
    let body;
    if (view.ay === 2) {   // side view: the cylinder is a rectangle 2r wide, 2h high
      body = el('rect', {x: x - r * PX_PER_M, y: y - hh * PX_PER_M, width: 2 * r * PX_PER_M,
                         height: 2 * hh * PX_PER_M});
    } else {
      body = el('circle', {cx: x, cy: y, r: r * PX_PER_M});
    }
    body.setAttribute('fill', fill);
    body.setAttribute('fill-opacity', 0.25);
    body.setAttribute('stroke', fill);
    body.setAttribute('stroke-width', 2);
    body.setAttribute('class', 'drone');
    body.setAttribute('data-drone', name);
    layer.append(body);
    layer.append(el('circle', {cx: x, cy: y, r: 3, fill: PALETTE[i % PALETTE.length]}));
    layer.append(el('text', {x: x + 5, y: y - 5, 'font-size': 11, fill: '#1d2330'},
                    name));
  });
  view.layer.replaceWith(layer);
  view.layer = layer;
}

// ---- the tables ----------------------------------------------------------------------------
function cell(tr, text, cls) {
  const td = document.createElement('td');
  td.textContent = text;
  if (cls) td.className = cls;
  tr.append(td);
  return td;
}

function battery(row) {
  const parts = [];
  if (row.battery_voltage !== null && row.battery_voltage !== undefined)
    parts.push(`${row.battery_voltage.toFixed(1)} V`);
  if (row.battery_remaining !== null && row.battery_remaining !== undefined)
    parts.push(`${row.battery_remaining} %`);
  return parts.join(' ') || '-';
}

function drawDrones(s) {
  const body = $('drones').tBodies[0];
  const rows = (s.status && s.status.drones) || s.team.drones.map(d => ({drone: d}));
  const trs = rows.map(row => {
    const tr = document.createElement('tr');
    tr.id = `row-${row.drone}`;
    tr.dataset.drone = row.drone;
    cell(tr, row.drone);
    const link = row.link === null || row.link === undefined ? '-' : row.link;
    cell(tr, link, row.link === 'up' ? 'link good' : 'link bad');
    cell(tr, row.armed === null || row.armed === undefined ? '-' : (row.armed ? 'yes' : 'no'),
         'armed');
    cell(tr, row.mode || '-', 'mode');
    const health = row.healthy === undefined || row.healthy === null ? '?' :
      (row.healthy ? 'ok' : `FAULT: ${row.problem || ''}`);
    cell(tr, health, row.healthy ? 'health good' : 'health bad');
    cell(tr, battery(row), 'battery');
    cell(tr, fmt(row.error, 3), 'error num');
    const p = row.position;
    const position = cell(tr, p ? p.map(v => v.toFixed(2)).join(', ') : '-', 'position num');
    if (p) position.dataset.position = JSON.stringify(p);
    return tr;
  });
  body.replaceChildren(...trs);
}

function drawHistory(s) {
  const trs = s.history.slice().reverse().map(h => {
    const tr = document.createElement('tr');
    tr.dataset.switchId = h.switch_id;
    cell(tr, h.switch_id, 'num');
    cell(tr, h.pattern || '?');
    cell(tr, clock(h.start));
    cell(tr, fmt(h.duration, 2), 'duration num');
    cell(tr, fmt(h.min_separation, 2), 'separation num');
    cell(tr, h.held ? 'held' : (h.flying ? 'flying' : (s.now < h.start ? 'starting' : 'done')),
         'state');
    return tr;
  });
  $('history').tBodies[0].replaceChildren(...trs);
  const events = s.events.slice().reverse().map(e => {
    const tr = document.createElement('tr');
    cell(tr, clock(e.time));
    let what = e.op;
    if (e.op === 'switch' && e.request && e.request.pattern) what += ` ${e.request.pattern}`;
    cell(tr, what);
    cell(tr, `${e.ok ? 'ok' : 'REFUSED'}: ${e.message}`, e.ok ? 'good' : 'bad');
    return tr;
  });
  $('events').tBodies[0].replaceChildren(...events);
}

function drawControls(s) {
  const why = [];
  for (const [op, reason] of Object.entries(s.controls)) {
    const button = $(`btn-${op}`);
    if (!button) continue;
    button.disabled = reason !== '';
    button.title = reason;
    if (reason) why.push(`${op}: ${reason}`);
  }
  $('why').replaceChildren(...why.map(text => {
    const li = document.createElement('li');
    li.textContent = text;
    return li;
  }));
  const names = s.patterns.length ? s.patterns.map(p => p.name) :
    ['circle', 'rectangle', 'octagon', 'pentagram', 'heart'];
  const key = names.join(',');
  if (key !== patternsShown) {
    const select = $('pattern'), chosen = select.value;
    select.replaceChildren(...names.map(name => {
      const option = document.createElement('option');
      option.value = option.textContent = name;
      return option;
    }));
    if (names.includes(chosen)) select.value = chosen;
    patternsShown = key;
  }
}

function render(s) {
  state = s;
  const key = JSON.stringify(s.team.room);
  if (key !== roomKey) {
    views = [makeView($('top-view'), s.team.room, 0, 1),
             makeView($('side-view'), s.team.room, 1, 2)];
    roomKey = key;
  }
  views.forEach(view => drawView(view, s));
  drawDrones(s);
  drawHistory(s);
  drawControls(s);
  const banner = $('banner');
  banner.hidden = !s.status_error;
  banner.textContent = s.status_error || '';
  const status = s.status;
  let team = '';
  if (status) {
    team = status.healthy ? 'team healthy' : 'team NOT healthy';
    if (status.pattern) team += ` · switch ${status.pattern.switch_id} ` +
      `(${status.pattern.pattern || '?'})${status.pattern.held ? ' held' : ''}`;
    if (status.hold) team += ` · last hold ${status.hold.hold_id}: ${status.hold.reason}`;
  }
  $('team-state').textContent = team;
  document.body.dataset.updated = String(s.now);
}

// ---- the link to the server ----------------------------------------------------------------
function connect() {
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`;
  socket = new WebSocket(url);
  socket.onopen = () => {
    $('connection').textContent = 'live';
    $('connection').className = 'good';
  };
  socket.onmessage = event => render(JSON.parse(event.data));
  socket.onclose = () => {
    $('connection').textContent = 'disconnected: reconnecting…';
    $('connection').className = 'bad';
    setTimeout(connect, 1000);
  };
}

function showResult(answer) {
  const result = $('result');
  result.textContent = `${answer.op}: ${answer.ok ? 'ok' : 'REFUSED'}: ${answer.message}`;
  result.className = `result ${answer.ok ? 'ok' : 'refused'}`;
  result.dataset.op = answer.op;
  result.dataset.ok = String(answer.ok);
  result.dataset.id = String(answer.id || 0);
}

async function send(op, fields) {
  const result = $('result');
  result.textContent = `${op}: sent, waiting for the answer…`;
  result.className = 'result';
  result.dataset.op = op;
  result.dataset.ok = '';
  try {
    const response = await fetch('/api/command', {
      method: 'POST', headers: {'Content-Type': 'application/json'},
      body: JSON.stringify(Object.assign({op}, fields || {})),
    });
    showResult(await response.json());
  } catch (error) {
    showResult({op, ok: false, message: `no answer from the console server: ${error}`});
  }
}

function setup() {
  $('btn-takeoff').onclick = () => send('takeoff', {height: $('height').value});
  $('btn-switch').onclick = () => send('switch', {
    pattern: $('pattern').value, scale: $('scale').value, tilt: $('tilt').value,
    yaw: $('yaw').value});
  $('btn-hold').onclick = () => send('hold');
  $('btn-land').onclick = () => send('land');
  $('btn-emergency').onclick = () => { $('confirm').hidden = false; };
  $('cancel-emergency').onclick = () => { $('confirm').hidden = true; };
  $('confirm-emergency').onclick = () => {
    $('confirm').hidden = true;
    send('emergency');
  };
  for (const op of ['takeoff', 'switch', 'hold', 'land']) $(`btn-${op}`).disabled = true;
  connect();
}

window.addEventListener('DOMContentLoaded', setup);

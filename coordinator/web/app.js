// The shelf-fleet dashboard: eight pages over the coordinator's JSON API,
// kept live by the /api/events stream. No framework and nothing fetched
// from outside the coordinator.
'use strict';

const $ = id => document.getElementById(id);
// What the Content-Security-Policy blocked, if anything (the browser test
// checks it stays empty).
const cspViolations = [];
document.addEventListener('securitypolicyviolation', e => cspViolations.push(`${e.violatedDirective}: ${e.blockedURI || 'inline'}`));
const esc = s => String(s ?? '').replace(/[&<>"']/g, c => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
const stateName = s => (typeof s === 'string' ? s : Object.keys(s)[0]).toLowerCase();
const stateRobot = s => (typeof s === 'string' ? '' : (Object.values(s)[0].robot || ''));
const stateReason = s => (typeof s === 'string' ? '' : (Object.values(s)[0].reason || ''));
const when = ms => ms ? new Date(ms).toLocaleTimeString() : '';
const rowsText = r => typeof r === 'string' ? 'rows filling the depth' : `${r.Count} row${r.Count === 1 ? '' : 's'}`;
const count = (n, word) => `<b>${n}</b> ${word}${n === 1 ? '' : 's'}`;

async function api(method, path, body) {
  const init = { method, headers: {} };
  if (body !== undefined) { init.headers['content-type'] = 'application/json'; init.body = JSON.stringify(body); }
  const res = await authFetch(path, init);
  const text = await res.text();
  const data = text ? JSON.parse(text) : null;
  if (!res.ok) {
    // The answer stays on the error: a refused confirmation (422) carries
    // the teaching session and the slots the robot cannot reach.
    const err = new Error(data && (data.error || data.refused) ? (data.error || data.refused) : `${res.status} ${res.statusText}`);
    err.status = res.status; err.data = data;
    throw err;
  }
  return data;
}

// ------------------------------------------------------------ live model
const model = { robots: new Map(), jobsDirty: true, programsDirty: true, shelvesDirty: true };
let page = 'fleet';
let renderQueued = false;

function scheduleRender() {
  if (renderQueued) return;
  renderQueued = true;
  setTimeout(() => { renderQueued = false; render(); }, 200);
}

async function loadRobots() {
  const list = await api('GET', '/api/robots');
  model.robots = new Map(list.map(r => [r.robot, r]));
}

function connectEvents() {
  streamEvents('/api/events', (name, data) => {
    if (name !== 'fleet') return;
    const u = JSON.parse(data);
    for (const r of u.robots) model.robots.set(r.robot, r);
    if (u.jobs.length) model.jobsDirty = true;
    if ((u.shelves && u.shelves.length) || (u.shelves_removed && u.shelves_removed.length)) model.shelvesDirty = true;
    if (u.programs) { model.programsDirty = true; programCache.clear(); }
    if (u.resync) { loadRobots().then(scheduleRender); model.jobsDirty = model.programsDirty = model.shelvesDirty = true; }
    scheduleRender();
  }, on => $('live').classList.toggle('on', on));
}

function summary() {
  const robots = [...model.robots.values()];
  const online = robots.filter(r => r.status !== 'Offline').length;
  const working = robots.filter(r => r.status === 'Working').length;
  $('summary').textContent = `${robots.length} robot${robots.length === 1 ? '' : 's'} · ${online} online · ${working} working`;
}

// ------------------------------------------------------------ fleet page
const ROBOTS_PER_PAGE = 48;
let robotPage = 0;

function renderFleet() {
  const store = $('robot-store').value, status = $('robot-status').value, q = $('robot-search').value.trim().toLowerCase();
  const robots = [...model.robots.values()].sort((a, b) => a.robot.localeCompare(b.robot));
  const stores = [...new Set(robots.map(r => r.store))].sort();
  const storeSel = $('robot-store');
  if (storeSel.options.length - 1 !== stores.length) {
    storeSel.innerHTML = '<option value="">all stores</option>' + stores.map(s => `<option value="${esc(s)}">${esc(s)}</option>`).join('');
    storeSel.value = store;
  }
  const counts = {};
  for (const r of robots) counts[r.status.toLowerCase()] = (counts[r.status.toLowerCase()] || 0) + 1;
  $('robot-counts').innerHTML = Object.entries(counts).map(([k, v]) => `<span class="badge ${k}">${v} ${k}</span>`).join('');
  const shown = robots.filter(r => (!store || r.store === store) && (!status || r.status.toLowerCase() === status) && (!q || r.robot.toLowerCase().includes(q)));
  const pages = Math.max(1, Math.ceil(shown.length / ROBOTS_PER_PAGE));
  robotPage = Math.min(robotPage, pages - 1);
  $('robot-page').textContent = `${shown.length} shown · page ${robotPage + 1}/${pages}`;
  $('robots').innerHTML = shown.slice(robotPage * ROBOTS_PER_PAGE, (robotPage + 1) * ROBOTS_PER_PAGE).map(r => {
    const st = r.status.toLowerCase();
    const pct = r.progress.total ? Math.round(100 * r.progress.placed / r.progress.total) : 0;
    const job = r.current_job ? `job ${esc(r.current_job[0])} · ${r.progress.placed}/${r.progress.total} placed` : 'no job';
    const action = st === 'offline' ? '' : st === 'paused'
      ? `<button class="needs-operator" data-resume="${esc(r.robot)}">resume</button>` : `<button class="needs-operator" data-pause="${esc(r.robot)}">pause</button>`;
    return `<div class="card ${st}" data-robot="${esc(r.robot)}">
      <div class="name"><span>${esc(r.robot)}</span><span class="badge ${st}">${st}</span></div>
      <div class="meta">${esc(r.store)} · aisle ${r.aisle} · battery ${Math.round(r.battery * 100)}%</div>
      <div class="meta">${job}</div><progress class="bar" max="100" value="${pct}"></progress>
      <div class="meta actions">${action}</div></div>`;
  }).join('');
}

$('robots').addEventListener('click', async ev => {
  const pause = ev.target.dataset.pause, resume = ev.target.dataset.resume;
  if (!pause && !resume) return;
  ev.target.disabled = true;
  try { await api('POST', `/api/robots/${encodeURIComponent(pause || resume)}/${pause ? 'pause' : 'resume'}`); }
  catch (e) { alert(e.message); }
});
for (const id of ['robot-store', 'robot-status']) $(id).addEventListener('change', () => { robotPage = 0; renderFleet(); });
$('robot-search').addEventListener('input', () => { robotPage = 0; renderFleet(); });
$('robot-prev').onclick = () => { robotPage = Math.max(0, robotPage - 1); renderFleet(); };
$('robot-next').onclick = () => { robotPage += 1; renderFleet(); };

// ------------------------------------------------------------ jobs page
const JOBS_PER_PAGE = 25;
let jobOffset = 0;

async function renderJobs() {
  if (!model.jobsDirty) return;
  model.jobsDirty = false;
  const state = $('job-state').value;
  const q = new URLSearchParams({ offset: jobOffset, limit: JOBS_PER_PAGE });
  if (state) q.set('state', state);
  const page = await api('GET', `/api/jobs?${q}`);
  const pages = Math.max(1, Math.ceil(page.total / JOBS_PER_PAGE));
  $('job-page').textContent = `${page.total} jobs · page ${Math.floor(jobOffset / JOBS_PER_PAGE) + 1}/${pages}`;
  $('jobs').innerHTML = page.jobs.map(j => {
    const st = stateName(j.state);
    const ended = ['completed', 'failed', 'cancelled'].includes(st);
    const robot = stateRobot(j.state) || (j.waiting ? `<span class="history">${esc(j.waiting)}</span>` : '');
    const why = stateReason(j.state);
    const audit = j.cause && j.cause.audit;
    const cause = audit ? `<div class="history">from audit ${esc(audit.audit)}: ${audit.filled}/${audit.slots} filled</div>` : '';
    return `<tr data-job="${esc(j.job.id)}" data-state="${st}">
      <td><a href="#jobs" data-open-job="${esc(j.job.id)}">${esc(j.job.id)}</a>${j.job.quantity === 'Audit' ? ' <span class="badge queued">audit</span>' : ''}${cause}</td><td>${esc(j.job.store)}</td>
      <td>${j.job.shelf.aisle}/${j.job.shelf.bay}/${j.job.shelf.board}</td>
      <td>${esc(j.job.program.id)} v${j.job.program.version}</td>
      <td><span class="badge ${st}">${st}</span>${why ? `<div class="history">${esc(why)}</div>` : ''}</td>
      <td class="num">${j.job.priority}</td><td>${robot}</td>
      <td class="num">${j.job.quantity === 'Audit' ? 'audit' : `${j.progress.placed}/${j.progress.total || (j.job.quantity.Items ?? 'fill')}`}</td>
      <td class="num">${esc(new Date(j.job.created_ms).toLocaleString())}</td>
      <td>${ended ? (st === 'completed' ? '' : `<button class="needs-operator" data-retry="${esc(j.job.id)}">retry</button>`) : `<button class="needs-operator" data-cancel="${esc(j.job.id)}">cancel</button>`}</td></tr>`;
  }).join('');
}

$('jobs').addEventListener('click', async ev => {
  if (ev.target.dataset.openJob) { ev.preventDefault(); openJob(ev.target.dataset.openJob); return; }
  const { cancel, retry } = ev.target.dataset;
  const id = cancel || retry;
  if (!id) return;
  ev.target.disabled = true;
  try {
    const r = await api('POST', `/api/jobs/${encodeURIComponent(id)}/${cancel ? 'cancel' : 'retry'}`);
    if (retry) { const msg = $('job-msg'); msg.className = 'msg ok'; msg.textContent = `job ${r.job} queued (a retry of ${id})`; msg.dataset.job = r.job; jobOffset = 0; }
    model.jobsDirty = true; renderJobs();
  } catch (e) { alert(e.message); ev.target.disabled = false; }
});
$('job-state').onchange = () => { jobOffset = 0; model.jobsDirty = true; renderJobs(); };
$('job-prev').onclick = () => { jobOffset = Math.max(0, jobOffset - JOBS_PER_PAGE); model.jobsDirty = true; renderJobs(); };
$('job-next').onclick = () => { jobOffset += JOBS_PER_PAGE; model.jobsDirty = true; renderJobs(); };
$('job-mode').onchange = () => $('job-items-label').classList.toggle('hidden', $('job-mode').value !== 'items');

async function fillJobForm() {
  const programs = await api('GET', '/api/programs');
  const sel = $('job-program'), keep = sel.value;
  sel.innerHTML = programs.map(p => `<option value="${esc(p.id)}">${esc(p.id)} (${esc(p.product)}, v${p.latest_version})</option>`).join('');
  if (keep) sel.value = keep;
  const stores = (await api('GET', '/api/stores')).map(s => s.store);
  const ss = $('job-store'), keepStore = ss.value;
  ss.innerHTML = stores.map(s => `<option value="${esc(s)}">${esc(s)}</option>`).join('');
  if (keepStore) ss.value = keepStore;
}

$('job-form').addEventListener('submit', async ev => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  const spec = {
    store: f.get('store'),
    // The board's size is the store layout's; the coordinator fills it in.
    shelf: { aisle: +f.get('aisle'), bay: +f.get('bay'), board: +f.get('board'), geometry: { width_m: 1.0, depth_m: 0.4, clearance_m: 0.35 } },
    program: f.get('program'), program_version: null,
    quantity: f.get('mode') === 'fill' ? 'Fill' : { Items: +f.get('items') },
    priority: +f.get('priority'), not_before_ms: null, deadline_ms: null,
  };
  const msg = $('job-msg');
  try {
    const r = await api('POST', '/api/jobs', spec);
    msg.className = 'msg ok'; msg.textContent = `job ${r.job} queued`; msg.dataset.job = r.job;
    model.jobsDirty = true; jobOffset = 0; renderJobs();
  } catch (e) { msg.className = 'msg err'; msg.textContent = e.message; }
});

// ------------------------------------------------------------ programs page
const STANDARD_SHELF = { width_m: 1.0, depth_m: 0.4, clearance_m: 0.35 };

async function renderPrograms() {
  if (!model.programsDirty) return;
  model.programsDirty = false;
  const list = await api('GET', '/api/programs');
  const cards = await Promise.all(list.map(async s => {
    const versions = await api('GET', `/api/programs/${encodeURIComponent(s.id)}/versions`);
    const p = versions[versions.length - 1];
    const pic = await layoutOf(p.goal, p.product, STANDARD_SHELF);
    // The robot's check when it was taught (404: uploaded or imported).
    const reach = await api('GET', `/api/programs/${encodeURIComponent(p.id)}/reach?version=${p.version}`).catch(() => null);
    const prov = p.provenance;
    const history = versions.slice().reverse().map(v => `<div>v${v.version}: ${esc(rowsText(v.goal.rows))} × ${v.goal.columns} × ${v.goal.stacks}
      · taught by ${esc(v.provenance.robot)} in ${esc(v.provenance.store)} ${new Date(v.provenance.taught_at_ms).toLocaleString()}${v.provenance.parent_version ? ` (revises v${v.provenance.parent_version})` : ''}
      · <a href="#programs" data-download="/api/programs/${encodeURIComponent(v.id)}?version=${v.version}" data-file="${esc(v.id)}-v${v.version}.json">json</a></div>`).join('');
    return `<div class="card idle" data-program="${esc(p.id)}">
      <div class="name"><span>${esc(p.id)}</span><span class="badge">v${p.version}</span></div>
      <div class="meta">${esc(p.product.name)} (${esc(p.product.shape)}, ${Math.round(p.product.width_m * 1000)}×${Math.round(p.product.depth_m * 1000)}×${Math.round(p.product.height_m * 1000)} mm) · ${esc(pic.label)}</div>
      <div class="meta">${p.actions.map(a => {
        const o = reach && reach.actions.find(o => o.name === a.name);
        return `${esc(ACTION_NAMES[a.name] || a.name)} (${esc(o ? SOURCE_NAMES[o.source] || o.source : 'imported')})`;
      }).join(', ')} · last taught by ${esc(prov.robot)}</div>
      <div class="meta reach-summary">${reach ? (reach.checked ? `reach: ${reach.slots - reach.unreached.length} of ${reach.slots} slots on the taught ${reach.shelf.width_m} × ${reach.shelf.depth_m} m shelf${reach.accepted_partial ? ' (saved as partial)' : ''}` : 'reach: not checked (no arm model)') : 'reach: not checked on a robot'}</div>
      ${pictures(STANDARD_SHELF, p.product, pic, pic.slots.length, 300)}
      <details class="history"><summary>${versions.length} version${versions.length > 1 ? 's' : ''}</summary>${history}</details></div>`;
  }));
  $('programs').innerHTML = cards.join('') || '<p>No programs yet: teach one.</p>';
}

// ------------------------------------------------------------ teach page
// answer: the session after its last step; refusal: the robot's reach
// check when it refused the confirmation; added: library actions the
// teacher added to this session.
const teach = { answer: null, products: [], refusal: null, added: [] };
const ACTION_NAMES = { place_front: 'place from the front', place_top: 'place from the top', push_left: 'push left', push_left_back: 'push left and back' };
const SOURCE_NAMES = { shape_library: 'shape library', added_by_teacher: 'added by you', demonstrated: 'demonstrated' };

async function fillTeachSetup() {
  const robots = [...model.robots.values()].filter(r => r.status !== 'Offline').sort((a, b) => a.robot.localeCompare(b.robot));
  const rs = $('teach-robot'), keep = rs.value;
  rs.innerHTML = robots.map(r => `<option value="${esc(r.robot)}">${esc(r.robot)} (${esc(r.store)}, ${r.status.toLowerCase()})</option>`).join('');
  if (keep) rs.value = keep;
  if (!teach.products.length) {
    teach.products = await api('GET', '/api/products');
    $('teach-product').innerHTML = teach.products.map((p, i) => `<option value="${i}">${esc(p.name)}</option>`).join('');
  }
}

$('teach-setup').addEventListener('submit', async ev => {
  ev.preventDefault();
  const product = teach.products[+$('teach-product').value];
  const shelf = { width_m: +$('teach-width').value, depth_m: +$('teach-depth').value, clearance_m: +$('teach-clearance').value };
  try {
    if (teach.answer) await api('DELETE', `/api/teach/${teach.answer.session}`).catch(() => {});
    const a = await api('POST', '/api/teach', { robot: $('teach-robot').value, product, shelf });
    $('teach-msg').className = 'msg ok';
    const at = model.robots.get(a.robot);
    $('teach-msg').textContent = `session ${a.session} on ${a.robot}` + (at ? `, which stands in ${at.store} aisle ${at.aisle}` : '');
    // The product's name: a program taught again for the same product is
    // its next version.
    $('teach-program').value = product.name.toLowerCase().replace(/[^a-z0-9]+/g, '-').replace(/^-|-$/g, '');
    $('teach-result').textContent = '';
    $('teach-done').textContent = '';
    teach.refusal = null; teach.added = [];
    showTeach(a);
  } catch (e) { $('teach-msg').className = 'msg err'; $('teach-msg').textContent = e.message; }
});

function showTeach(a) {
  teach.answer = a;
  const work = $('teach-work');
  work.classList.remove('hidden');
  // For people nothing; for the browser test, when each step has landed.
  work.dataset.steps = a.view.steps;
  work.dataset.placed = a.view.placements.length;
  const token = $('teach-token');
  token.classList.toggle('round', a.product.shape === 'Cylinder' || a.product.shape === 'Cone');
  token.textContent = a.product.name.split(' ')[0];
  drawTeachShelf();
  showReach();
  const v = a.view, o = v.observation, c = v.constraints;
  const gap = g => g ? `${g.class.toLowerCase()} (${Math.round(g.mean_m * 1000)} mm)` : '–';
  $('teach-estimate').innerHTML = `estimate: ${count(o.objects, 'object')}, ${count(o.rows, 'row')} × ${count(o.columns, 'column')} × ${count(o.stacks, 'stack')},
    row gap ${gap(o.row_gap)}, column gap ${gap(o.column_gap)} · ${count(v.remaining, 'arrangement')} remain${v.remaining === 1 ? 's' : ''}`;
  const value = { Rows: c.rows, Columns: c.columns, Stacks: c.stacks, RowGap: c.row_gap, ColumnGap: c.column_gap, Layout: c.layout };
  for (const sel of document.querySelectorAll('#teach-specify select')) sel.value = value[sel.dataset.param] ?? '';
  // A suggestion that cannot fit this shelf is left out, and said so.
  const unfit = a.pictures.filter(pic => pic.error);
  $('teach-suggestions').innerHTML = a.pictures.map((pic, i) => {
    if (pic.error) return '';
    const p = v.suggestions[i].probability;
    return `<figure class="suggestion" data-index="${i}" title="select this arrangement" tabindex="0" role="button" aria-label="select ${esc(pic.label)}">
      <div class="view-label">from the front</div>${shelfPicture(a.shelf, a.product, frontSlots(pic.slots), pic.slots.length, 'front', { width: 230 })}
      <div class="view-label">from above</div>${shelfPicture(a.shelf, a.product, pic.slots, pic.slots.length, 'top', { width: 230 })}
      <figcaption><span class="p">${(100 * p).toFixed(p < 0.1 ? 1 : 0)}%</span> ${esc(pic.label)}</figcaption></figure>`;
  }).join('') + (unfit.length ? `<p class="muted" id="teach-unfit">${unfit.length} more suggestion${unfit.length === 1 ? '' : 's'} left out: ${unfit.map(p => esc(p.error)).join('; ')}</p>` : '');
}

function drawTeachShelf() {
  const a = teach.answer;
  const placed = a.view.placements;
  const round = a.product.shape === 'Cylinder' || a.product.shape === 'Cone';
  const extraTop = (scale, H) => placed.map((p, i) => {
    const w = a.product.width_m * scale, d = a.product.depth_m * scale, cx = p.x * scale, cy = H - p.y * scale;
    const label = p.stack ? `<text x="${cx}" y="${cy + 4}" font-size="10" text-anchor="middle">+${p.stack}</text>` : '';
    return (round ? `<ellipse class="placed" data-i="${i}" cx="${cx}" cy="${cy}" rx="${w / 2}" ry="${d / 2}"/>`
      : `<rect class="placed" data-i="${i}" x="${cx - w / 2}" y="${cy - d / 2}" width="${w}" height="${d}"/>`) + label;
  }).join('');
  const extraFront = (scale, H) => placed.map(p => {
    const w = a.product.width_m * scale, h = a.product.height_m * scale;
    return `<rect class="placed" x="${p.x * scale - w / 2}" y="${H - (p.stack + 1) * h}" width="${w}" height="${h}" opacity="${1 - Math.min(0.6, p.y / a.shelf.depth_m)}"/>`;
  }).join('');
  // The slots the robot said it cannot reach, over what was demonstrated.
  const unreached = teach.refusal ? teach.refusal.unreached : [];
  const markTop = (scale, H) => unreached.map(u => {
    const w = a.product.width_m * scale, d = a.product.depth_m * scale, cx = u.x_m * scale, cy = H - u.y_m * scale;
    return `<rect class="unreached" x="${cx - w / 2}" y="${cy - d / 2}" width="${w}" height="${d}"><title>row ${u.row}, column ${u.column}, stack ${u.stack}: ${esc(u.reason)}</title></rect>`;
  }).join('');
  const markFront = (scale, H) => unreached.map(u => {
    const w = a.product.width_m * scale, h = a.product.height_m * scale;
    return `<rect class="unreached" x="${u.x_m * scale - w / 2}" y="${H - (u.stack + 1) * h}" width="${w}" height="${h}"><title>row ${u.row}, column ${u.column}, stack ${u.stack}</title></rect>`;
  }).join('');
  // Both pictures at one scale, the top view at most 420 px high.
  const width = Math.min(520, 420 * a.shelf.width_m / a.shelf.depth_m);
  $('teach-shelf').innerHTML = shelfPicture(a.shelf, a.product, [], 0, 'top', { width, cls: 'drop', extra: (sc, H) => extraTop(sc, H) + markTop(sc, H) + teachCursorMark(sc, H) });
  $('teach-front').innerHTML = `<div class="view-label">from the front</div>` + shelfPicture(a.shelf, a.product, [], 0, 'front', { width, maxHeight: 1e9, extra: (sc, H) => extraFront(sc, H) + markFront(sc, H) });
}

// The robot's reach check after a refused confirmation, and the actions
// the program would be performed with, each with where it comes from.
function showReach() {
  const r = teach.refusal, box = $('teach-reach');
  box.classList.toggle('hidden', !r);
  $('teach-work').dataset.unreached = r ? r.unreached.length : 0;
  if (r) {
    const slots = r.unreached.map(u => `<li>row ${u.row + 1}, column ${u.column + 1}, stack ${u.stack + 1}: ${esc(u.reason)}</li>`).join('');
    $('teach-reach-text').innerHTML = `The robot can reach <b>${r.slots - r.unreached.length} of ${r.slots}</b> slots on this shelf; the red ones are out of reach:<ul class="unreached-list">${slots}</ul>`;
  }
  const actions = r ? r.actions.map(o => `${esc(ACTION_NAMES[o.name] || o.name)} (${esc(SOURCE_NAMES[o.source] || o.source)})`)
    : teach.added.map(n => `${esc(ACTION_NAMES[n] || n)} (added by you)`);
  $('teach-actions').innerHTML = actions.length ? `actions: ${actions.join(', ')}` : 'actions: the shape library\'s for this arrangement';
}

// Where a drop at client (cx, cy) lands in the shelf frame, snapped: onto an
// item (a stack), or against a neighbour closer than 2 cm (touching).
function dropToPlacement(cx, cy) {
  const a = teach.answer, svg = document.querySelector('#teach-shelf svg');
  const box = svg.getBoundingClientRect();
  const scale = box.width / a.shelf.width_m;
  let x = (cx - box.left) / scale, y = (box.bottom - cy) / scale;
  if (x < 0 || y < 0 || x > a.shelf.width_m || y > a.shelf.depth_m) return null;
  const pw = a.product.width_m, pd = a.product.depth_m;
  const placed = a.view.placements;
  const under = placed.filter(p => Math.abs(p.x - x) < pw / 2 && Math.abs(p.y - y) < pd / 2);
  if (under.length) {
    const top = under.reduce((m, p) => (p.stack > m.stack ? p : m));
    return { x: top.x, y: top.y, theta: 0, stack: top.stack + 1 };
  }
  x = Math.min(Math.max(x, pw / 2), a.shelf.width_m - pw / 2);
  y = Math.min(Math.max(y, pd / 2), a.shelf.depth_m - pd / 2);
  if ($('teach-snap').checked) {
    const SNAP = 0.02;
    const ground = placed.filter(p => p.stack === 0);
    const sameRow = ground.filter(p => Math.abs(p.y - y) < pd / 2);
    for (const p of sameRow) {
      const gap = Math.abs(p.x - x) - pw;
      if (gap < SNAP) { x = p.x + Math.sign(x - p.x || 1) * pw; y = p.y; break; }
    }
    const sameColumn = ground.filter(p => Math.abs(p.x - x) < pw / 2);
    for (const p of sameColumn) {
      const gap = Math.abs(p.y - y) - pd;
      if (gap < SNAP) { y = p.y + Math.sign(y - p.y || 1) * pd; x = p.x; break; }
    }
    if (y - pd / 2 < SNAP) y = pd / 2; // against the front edge
    x = Math.min(Math.max(x, pw / 2), a.shelf.width_m - pw / 2);
    y = Math.min(Math.max(y, pd / 2), a.shelf.depth_m - pd / 2);
  }
  const r = v => Math.round(v * 10000) / 10000;
  return { x: r(x), y: r(y), theta: 0, stack: 0 };
}

async function teachPost(path, body) {
  const msg = $('teach-result');
  try {
    const a = await api('POST', `/api/teach/${teach.answer.session}/${path}`, body);
    msg.className = 'msg'; msg.textContent = '';
    // A step that may change the goal makes the last check stale.
    if (path !== 'action') teach.refusal = null;
    showTeach(a);
    return a;
  } catch (e) {
    msg.className = 'msg err'; msg.textContent = e.message;
    if (e.status === 422 && e.data && e.data.reach) { teach.refusal = e.data.reach; showTeach(e.data); } else showTeach(teach.answer);
    return null;
  }
}

async function dropAt(cx, cy) {
  const p = dropToPlacement(cx, cy);
  if (p) await teachPost('demonstrate', p);
}

// Pointer-based drag and drop: works with a mouse, a pen and on tablets.
(function dragAndDrop() {
  const token = $('teach-token');
  let ghost = null;
  token.addEventListener('pointerdown', ev => {
    ev.preventDefault();
    token.setPointerCapture(ev.pointerId);
    ghost = token.cloneNode(true);
    ghost.classList.add('ghost');
    ghost.removeAttribute('id');
    document.body.appendChild(ghost);
    move(ev);
  });
  const move = ev => { if (ghost) { ghost.style.left = `${ev.clientX - 22}px`; ghost.style.top = `${ev.clientY - 22}px`; } };
  token.addEventListener('pointermove', move);
  token.addEventListener('pointerup', ev => {
    if (!ghost) return;
    ghost.remove(); ghost = null;
    dropAt(ev.clientX, ev.clientY);
  });
  token.addEventListener('pointercancel', () => { if (ghost) { ghost.remove(); ghost = null; } });
  // A tap on the shelf places an item there too.
  $('teach-shelf').addEventListener('click', ev => dropAt(ev.clientX, ev.clientY));
})();

$('teach-undo').onclick = () => teachPost('undo');
// The robot perceives the stocked shelf in front of it (paper Sec. III-F).
// Said full, the counts it sees become specifications (as infer-shelf).
$('teach-perceive').onclick = () => teachPost('perceive', { stocking: $('teach-stocking').value });
for (const sel of document.querySelectorAll('#teach-specify select')) {
  sel.addEventListener('change', () => {
    const parameter = sel.dataset.param, v = sel.value;
    if (!v) return teachPost('unspecify', { parameter });
    const value = parameter === 'Rows' ? { Rows: v } : (parameter === 'Columns' || parameter === 'Stacks') ? { Count: +v }
      : parameter === 'Layout' ? { Layout: v } : { Gap: v };
    teachPost('specify', { parameter, value });
  });
}
$('teach-suggestions').addEventListener('click', ev => {
  const fig = ev.target.closest('.suggestion');
  if (fig) teachPost('select', { index: +fig.dataset.index });
});
async function confirmTeach(acceptPartial) {
  const button = acceptPartial ? $('teach-partial') : $('teach-confirm');
  button.disabled = true;
  $('teach-result').className = 'msg'; $('teach-result').textContent = 'the robot checks every slot with its arm…';
  const a = await teachPost('confirm', { program: $('teach-program').value.trim(), accept_partial: acceptPartial });
  button.disabled = false;
  if (a && a.program) {
    // Shown outside the (now closed) session, so it stays visible.
    const r = a.reach, reach = r ? ` · ${r.checked ? `${r.slots - r.unreached.length} of ${r.slots} slots reachable${r.accepted_partial ? ', saved as partial: jobs skip the others' : ''}` : 'not checked (no arm model)'}` : '';
    const actions = r ? ` · actions: ${r.actions.map(o => `${esc(ACTION_NAMES[o.name] || o.name)} (${esc(SOURCE_NAMES[o.source] || o.source)})`).join(', ')}` : '';
    $('teach-done').className = 'msg ok';
    $('teach-done').innerHTML = `saved as <b id="teach-saved">${esc(a.program.id)} v${a.program.version}</b>, shared with the fleet${reach}${actions} ·
      <a href="#programs">see the library</a> · <a href="#jobs" id="teach-schedule">schedule it</a>`;
    $('teach-schedule').onclick = () => { setTimeout(() => { $('job-program').value = a.program.id; }, 300); };
    teach.answer = null; teach.refusal = null; teach.added = [];
    $('teach-result').textContent = '';
    $('teach-work').classList.add('hidden');
    model.programsDirty = true;
  }
}
$('teach-confirm').onclick = () => confirmTeach(false);
$('teach-partial').onclick = () => confirmTeach(true);
$('teach-add-top').onclick = async () => {
  const a = await teachPost('action', { action: 'place_top' });
  if (a) {
    if (!teach.added.includes('place_top')) teach.added.push('place_top');
    teach.refusal = null;
    showTeach(a);
    $('teach-result').className = 'msg ok';
    $('teach-result').textContent = 'added "place from the top": confirm again and the robot checks the slots with it';
  }
};
$('teach-cancel').onclick = async () => {
  if (teach.answer) await api('DELETE', `/api/teach/${teach.answer.session}`).catch(() => {});
  teach.answer = null; teach.refusal = null; teach.added = [];
  $('teach-work').classList.add('hidden');
};

// ------------------------------------------------------------ routing
async function render() {
  summary();
  try {
    if (page === 'fleet') renderFleet();
    else if (page === 'jobs') { const dirty = model.jobsDirty; await renderJobs(); if (dirty) await renderJobDetail(); }
    else if (page === 'shelves') { const dirty = model.shelvesDirty; await renderShelves(); if (dirty) await renderShelfDetail(); }
    else if (page === 'charts') await renderCharts();
    else if (page === 'programs') await renderPrograms();
    else if (page === 'map') await renderMap();
    else if (page === 'admin' && model.adminDirty) { model.adminDirty = false; await renderAdmin(); }
  } catch (e) { $('summary').textContent = `error: ${e.message}`; }
  renderAlerts();
}

async function show(name) {
  page = ['fleet', 'jobs', 'shelves', 'map', 'charts', 'programs', 'teach', 'admin'].includes(name) ? name : 'fleet';
  model.adminDirty = true;
  for (const s of document.querySelectorAll('.page')) s.classList.toggle('hidden', s.id !== `page-${page}`);
  for (const a of document.querySelectorAll('#nav a')) a.classList.toggle('active', a.dataset.page === page);
  model.jobsDirty = model.shelvesDirty = model.programsDirty = true;
  if (page === 'jobs') await fillJobForm().catch(e => { $('job-msg').textContent = e.message; });
  if (page === 'charts') renderCharts(true).catch(e => { $('charts').textContent = e.message; });
  if (page === 'teach') await fillTeachSetup().catch(e => { $('teach-msg').textContent = e.message; });
  render();
}

window.addEventListener('hashchange', () => show(location.hash.slice(1)));
// Program downloads carry the token.
document.addEventListener('click', ev => {
  const link = ev.target.closest('[data-download]');
  if (!link) return;
  ev.preventDefault();
  downloadWithToken(link.dataset.download, link.dataset.file).catch(e => alert(e.message));
});
$('logout').onclick = () => signOut('Signed out.');
let booted = false;
window.addEventListener('shelf-signed-in', () => {
  if (!booted) return;
  loadRobots().then(scheduleRender).catch(() => {});
  show(location.hash.slice(1));
});

(async () => {
  await signIn();
  booted = true;
  try { await loadRobots(); } catch (e) { $('summary').textContent = 'coordinator unreachable'; }
  connectEvents();
  await show(location.hash.slice(1));
  // A slow safety net besides the event stream (e.g. behind a proxy that
  // buffers it): refresh the visible page every 10 s.
  setInterval(() => { model.jobsDirty = model.shelvesDirty = true; if (page === 'fleet') loadRobots().then(scheduleRender); else scheduleRender(); }, 10000);
})();

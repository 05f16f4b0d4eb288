// The teach page: the paper's study interface (Fig. 7) on a teaching
// session a robot hosts: drag-and-drop demonstrations, perceiving the
// shelf, specifications, the four most likely arrangements to select, and
// the confirmation the robot checks with its arm.

import { $, api, count, esc, model } from './core.js';
import { frontSlots, shelfPicture } from './pictures.js';
import { teachCursorMark } from './teach-keys.js';

// answer: the session after its last step; refusal: the robot's reach
// check when it refused the confirmation; added: library actions the
// teacher added to this session.
export const teach = { answer: null, products: [], refusal: null, added: [] };
export const ACTION_NAMES = { place_front: 'place from the front', place_top: 'place from the top', push_left: 'push left', push_left_back: 'push left and back' };
export const SOURCE_NAMES = { shape_library: 'shape library', added_by_teacher: 'added by you', demonstrated: 'demonstrated' };

export async function fillTeachSetup() {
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

export function showTeach(a) {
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

export function drawTeachShelf() {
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
export function showReach() {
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
export function dropToPlacement(cx, cy) {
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

export async function teachPost(path, body) {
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

export async function dropAt(cx, cy) {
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
export async function confirmTeach(acceptPartial) {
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

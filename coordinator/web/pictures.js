// Shelf pictures for the dashboard: a shelf from the top or the front,
// its goal slots, which are filled (and which the camera could not see),
// and the layouts the coordinator computes for them. Loaded before app.js, which draws its pages with
// these (esc and api are app.js's, used only when a picture is drawn).

import { api, boundedCache, esc } from './core.js';

// What each goal slot holds. `filled` is either a count (the first
// `filled` slots in filling order, as the teach page and the library
// draw a goal) or a shelf record, whose filled, hidden (out of the
// camera's view at the last look), off-slot and label-turned lists name
// the slots.
export function slotState(filled) {
  if (typeof filled === 'number') return (s, i) => ((s.index ?? i) < filled ? 'full' : 'empty');
  const key = s => `${s.row}/${s.column}/${s.stack}`;
  const sets = ['filled', 'hidden', 'off_slot', 'label_turned'].map(f => new Set((filled[f] || []).map(key)));
  return s => sets[2].has(key(s)) ? 'off' : sets[3].has(key(s)) ? 'turned' : sets[0].has(key(s)) ? 'full' : sets[1].has(key(s)) ? 'hidden' : 'empty';
}

// Shelf frame: x from the left edge, y from the front edge, z up. Slots
// carry their filling index; the front view draws one cell per column and
// stack for every row behind it, marked by how many rows hold an item.
export function shelfPicture(shelf, product, slots, filled, view, opts = {}) {
  const depthLike = view === 'top' ? shelf.depth_m : shelf.clearance_m;
  // A deep or tall shelf is drawn narrower rather than off the screen.
  const scale = Math.min((opts.width || 300) / shelf.width_m, (opts.maxHeight || 420) / depthLike);
  const W = Math.round(shelf.width_m * scale);
  const H = Math.max(24, Math.round(depthLike * scale));
  const round = product.shape === 'Cylinder' || product.shape === 'Cone';
  const state = slotState(filled);
  const indexed = slots.map((s, index) => ({ ...s, index: s.index ?? index }));
  let body = `<rect class="board" x="0" y="0" width="${W}" height="${H}"/>`;
  const w = product.width_m * scale;
  const cells = groupCells(indexed, view === 'top' ? s => `${s.row}/${s.column}` : s => `${s.column}/${s.stack}`);
  for (const c of cells) {
    const states = c.slots.map(s => state(s));
    const full = states.filter(st => st === 'full' || st === 'off' || st === 'turned').length;
    // ('hidden' is the page's class for what is not shown: out of view is 'unseen'.)
    const cls = states.includes('off') ? 'full off' : states.includes('turned') ? 'full turned' : full ? 'full' : states.includes('hidden') ? 'unseen' : '';
    // Stacks above (from the top), or rows behind (from the front).
    const count = c.slots.length > 1 && w >= 30 ? `${full}/${c.slots.length}` : '';
    // A front cell with only rows at the back filled is drawn paler.
    const pale = view === 'front' && full > 0 && !c.slots.some(s => s.row === 0 && state(s) !== 'empty' && state(s) !== 'hidden');
    const title = `<title>${c.title(view)}: ${states.map(st => STATE_WORDS[st]).join(', ')}</title>`;
    const slotCls = `slot ${cls}${pale ? ' behind' : ''}`;
    if (view === 'top') {
      const d = product.depth_m * scale, cx = c.x * scale, cy = H - c.y * scale;
      const label = count ? `<text x="${cx}" y="${cy + 4}" font-size="10" text-anchor="middle" fill="#1e293b">×${count}</text>` : '';
      body += round
        ? `<ellipse class="${slotCls}" cx="${cx}" cy="${cy}" rx="${w / 2 - 0.5}" ry="${d / 2 - 0.5}">${title}</ellipse>${label}`
        : `<rect class="${slotCls}" x="${cx - w / 2 + 0.5}" y="${cy - d / 2 + 0.5}" width="${w - 1}" height="${d - 1}">${title}</rect>${label}`;
    } else {
      const h = product.height_m * scale, x = c.x * scale - w / 2, y = H - (c.z * scale) - h;
      const label = count && h >= 14 ? `<text x="${c.x * scale}" y="${y + h / 2 + 4}" font-size="10" text-anchor="middle" fill="#1e293b">${count}</text>` : '';
      body += `<rect class="${slotCls}" x="${x + 0.5}" y="${y + 0.5}" width="${w - 1}" height="${h - 1}" rx="${round ? 3 : 1}">${title}</rect>${label}`;
    }
  }
  if (opts.extra) body += opts.extra(scale, H);
  return `<svg class="shelf ${opts.cls || ''}" width="${W}" height="${H}" viewBox="0 0 ${W} ${H}" data-view="${view}">${body}</svg>`;
}

export const STATE_WORDS = { full: 'filled', empty: 'empty', hidden: 'out of view', off: 'off its slot', turned: 'label turned away' };

// Slots grouped into the cells a view draws: from above one per row and
// column (its stacks), from the front one per column and stack (the rows
// behind it). A cell stands where its front-most (or lowest) slot does.
export function groupCells(slots, keyOf) {
  const cells = new Map();
  for (const s of slots) {
    const key = keyOf(s);
    if (!cells.has(key)) cells.set(key, { slots: [] });
    cells.get(key).slots.push(s);
  }
  return [...cells.values()].map(c => {
    const first = c.slots.reduce((a, b) => (a.row <= b.row && a.stack <= b.stack ? a : b));
    return { ...c, x: first.x, y: first.y, z: first.z,
      title: view => view === 'top' ? `row ${first.row + 1}, column ${first.column + 1}` : `column ${first.column + 1}, stack ${first.stack + 1}` };
  });
}

// Every slot, for the front view too (kept for the pages that call it).
export function frontSlots(slots) {
  return slots.map((s, index) => ({ ...s, index }));
}

// What the colours of a shelf picture mean.
export const PICTURE_LEGEND = `<div class="legend"><span class="key full"></span>filled <span class="key behind"></span>filled behind the front row
  <span class="key empty"></span>empty <span class="key unseen"></span>out of the camera's view <span class="key off"></span>off its slot
  <span class="key turned"></span>label turned away</div>`;

// A goal's slots on a shelf, as the coordinator computes them (the
// newest 500 pictures kept).
export const pictureCache = boundedCache(500);
export function layoutOf(goal, product, shelf) {
  return pictureCache.get(JSON.stringify([goal, product, shelf]), () => api('POST', '/api/layout', { goal, product, shelf }));
}

export function pictures(shelf, product, pic, filled, width) {
  if (pic.error) return `<div class="msg err">${esc(pic.error)}</div>`;
  return `<div>${shelfPicture(shelf, product, frontSlots(pic.slots), filled, 'front', { width })}</div>
    <div class="picture-top">${shelfPicture(shelf, product, pic.slots, filled, 'top', { width })}</div>`;
}


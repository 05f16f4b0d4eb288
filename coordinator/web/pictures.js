// Shelf pictures for the dashboard: a shelf from the top or the front,
// its goal slots, which are filled, and the layouts the coordinator
// computes for them. Loaded before app.js, which draws its pages with
// these (esc and api are app.js's, used only when a picture is drawn).

// Shelf frame: x from the left edge, y from the front edge, z up.
function shelfPicture(shelf, product, slots, filled, view, opts = {}) {
  const depthLike = view === 'top' ? shelf.depth_m : shelf.clearance_m;
  // A deep or tall shelf is drawn narrower rather than off the screen.
  const scale = Math.min((opts.width || 300) / shelf.width_m, (opts.maxHeight || 420) / depthLike);
  const W = Math.round(shelf.width_m * scale);
  const H = Math.max(24, Math.round(depthLike * scale));
  const round = product.shape === 'Cylinder' || product.shape === 'Cone';
  let body = `<rect class="board" x="0" y="0" width="${W}" height="${H}"/>`;
  const cells = view === 'top' ? topCells(slots) : slots;
  cells.forEach((s, i) => {
    const full = view === 'top' ? s.filled(filled) : (s.index ?? i) < filled;
    const w = product.width_m * scale;
    if (view === 'top') {
      const d = product.depth_m * scale, cx = s.x * scale, cy = H - s.y * scale;
      const label = s.stacks > 1 && w >= 30 ? `<text x="${cx}" y="${cy + 4}" font-size="10" text-anchor="middle" fill="#1e293b">×${s.count(filled)}/${s.stacks}</text>` : '';
      body += round
        ? `<ellipse class="slot${full ? ' full' : ''}" cx="${cx}" cy="${cy}" rx="${w / 2 - 0.5}" ry="${d / 2 - 0.5}"/>${label}`
        : `<rect class="slot${full ? ' full' : ''}" x="${cx - w / 2 + 0.5}" y="${cy - d / 2 + 0.5}" width="${w - 1}" height="${d - 1}"/>${label}`;
    } else {
      const h = product.height_m * scale, x = s.x * scale - w / 2, y = H - (s.z * scale) - h;
      body += `<rect class="slot${full ? ' full' : ''}" x="${x + 0.5}" y="${y + 0.5}" width="${w - 1}" height="${h - 1}" rx="${round ? 3 : 1}"/>`;
    }
  });
  if (opts.extra) body += opts.extra(scale, H);
  return `<svg class="shelf ${opts.cls || ''}" width="${W}" height="${H}" viewBox="0 0 ${W} ${H}" data-view="${view}">${body}</svg>`;
}

// The top view shows one cell per (row, column); slots are filled in order,
// so a cell is full once its bottom slot is.
function topCells(slots) {
  const cells = new Map();
  slots.forEach((s, index) => {
    const key = `${s.row}/${s.column}`;
    if (!cells.has(key)) cells.set(key, { x: s.x, y: s.y, indices: [] });
    cells.get(key).indices.push(index);
  });
  return [...cells.values()].map(c => ({ ...c, stacks: c.indices.length,
    filled: f => c.indices.some(i => i < f), count: f => c.indices.filter(i => i < f).length }));
}

function frontSlots(slots) {
  // From the front only the frontmost row of each column shows; keep every
  // stack of row 0 (the front row) and its filling index.
  return slots.map((s, index) => ({ ...s, index })).filter(s => s.row === 0);
}

const pictureCache = new Map();
async function layoutOf(goal, product, shelf) {
  const key = JSON.stringify([goal, product, shelf]);
  if (!pictureCache.has(key)) pictureCache.set(key, api('POST', '/api/layout', { goal, product, shelf }));
  return pictureCache.get(key);
}

function pictures(shelf, product, pic, filled, width) {
  if (pic.error) return `<div class="msg err">${esc(pic.error)}</div>`;
  return `<div>${shelfPicture(shelf, product, frontSlots(pic.slots), filled, 'front', { width })}</div>
    <div class="picture-top">${shelfPicture(shelf, product, pic.slots, filled, 'top', { width })}</div>`;
}


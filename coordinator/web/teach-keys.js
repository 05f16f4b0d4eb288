// The teach page without a pointer: the shelf takes the focus (Tab), the
// arrow keys move a cursor one item at a time (with Shift, 1 cm), Enter or
// Space places an item there (stacking and snapping as a drop does),
// Backspace takes the last one back; each suggestion is a button (Enter
// selects it); the drop-downs and Confirm are plain controls. Uses
// app.js's teach, teachPost, dropToPlacement, $.
import { $ } from './core.js';

import { drawTeachShelf, dropToPlacement, teach, teachPost } from './teach.js';

// Where the cursor stands on the shelf, in metres (x from the left, y
// from the front), for the session `of`.
export const teachCursor = { x: 0, y: 0, of: null };

export function cursorReset() {
  const a = teach.answer;
  Object.assign(teachCursor, { x: a.product.width_m / 2, y: a.product.depth_m / 2, of: a.session });
}

// The cursor drawn over the shelf seen from above (drawTeachShelf calls
// this as part of its picture), only while the shelf has the focus.
export function teachCursorMark(scale, H) {
  const a = teach.answer;
  if (!a || teachCursor.of !== a.session || document.activeElement !== $('teach-shelf')) return '';
  const w = a.product.width_m * scale, d = a.product.depth_m * scale;
  return `<rect class="cursor" id="teach-cursor" x="${teachCursor.x * scale - w / 2}" y="${H - teachCursor.y * scale - d / 2}" width="${w}" height="${d}"/>`;
}

(function keyboardTeaching() {
  const shelf = $('teach-shelf');
  shelf.tabIndex = 0;
  shelf.setAttribute('role', 'application');
  shelf.setAttribute('aria-label', 'the shelf from above: arrow keys move the cursor, Enter places an item there, Backspace takes the last one back');
  const redraw = () => { if (teach.answer) drawTeachShelf(); };
  shelf.addEventListener('focus', () => { if (teach.answer && teachCursor.of !== teach.answer.session) cursorReset(); redraw(); });
  shelf.addEventListener('blur', redraw);
  shelf.addEventListener('keydown', async ev => {
    const a = teach.answer;
    if (!a) return;
    if (teachCursor.of !== a.session) cursorReset();
    const fine = ev.shiftKey ? 0.01 : null;
    const step = { ArrowLeft: [-(fine || a.product.width_m), 0], ArrowRight: [fine || a.product.width_m, 0],
      ArrowUp: [0, fine || a.product.depth_m], ArrowDown: [0, -(fine || a.product.depth_m)] }[ev.key];
    if (step) {
      ev.preventDefault();
      const half = [a.product.width_m / 2, a.product.depth_m / 2];
      teachCursor.x = Math.min(Math.max(teachCursor.x + step[0], half[0]), a.shelf.width_m - half[0]);
      teachCursor.y = Math.min(Math.max(teachCursor.y + step[1], half[1]), a.shelf.depth_m - half[1]);
      redraw();
    } else if (ev.key === 'Enter' || ev.key === ' ') {
      ev.preventDefault();
      // The cursor's centre in the page, where a drop would land.
      const box = shelf.querySelector('svg').getBoundingClientRect();
      const scale = box.width / a.shelf.width_m;
      const p = dropToPlacement(box.left + teachCursor.x * scale, box.bottom - teachCursor.y * scale);
      if (p) await teachPost('demonstrate', p);
      shelf.focus();
    } else if (ev.key === 'Backspace' || ev.key === 'Delete') {
      ev.preventDefault();
      await teachPost('undo');
      shelf.focus();
    }
  });
  // Suggestions are buttons: Enter or Space selects one.
  $('teach-suggestions').addEventListener('keydown', ev => {
    const fig = ev.target.closest('.suggestion');
    if (fig && (ev.key === 'Enter' || ev.key === ' ')) { ev.preventDefault(); teachPost('select', { index: +fig.dataset.index }); }
  });
})();

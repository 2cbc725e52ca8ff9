// Totals a Chrome trace of torch operators (`portrait3d stylize --profile FILE`) by operator:
// calls, self milliseconds (the time not spent in nested operators) and inclusive
// milliseconds, largest self time first, as a table.
//
// usage: node deploy/profile_summary.mjs TRACE.json [TOP]     (default: the top 25)
import { readFileSync } from 'node:fs';

const [path, top = '25'] = process.argv.slice(2);
if (!path) {
  console.error('usage: node deploy/profile_summary.mjs TRACE.json [TOP]');
  process.exit(2);
}
const events = JSON.parse(readFileSync(path, 'utf8')).filter((e) => e.ph === 'X');
const byThread = new Map();
for (const e of events) {
  if (!byThread.has(e.tid)) byThread.set(e.tid, []);
  byThread.get(e.tid).push(e);
}
const totals = new Map();
const entry = (name) => {
  if (!totals.has(name)) totals.set(name, { calls: 0, self: 0, inclusive: 0 });
  return totals.get(name);
};
let traced = 0;
for (const list of byThread.values()) {
  // Parents start first and, at the same start, last longer.
  list.sort((a, b) => a.ts - b.ts || b.dur - a.dur);
  const stack = [];
  for (const e of list) {
    while (stack.length && stack.at(-1).ts + stack.at(-1).dur <= e.ts) stack.pop();
    const t = entry(e.name);
    t.calls += 1;
    t.self += e.dur;
    if (stack.length) {
      entry(stack.at(-1).name).self -= e.dur;
    } else {
      traced += e.dur;
    }
    // Recursion (an operator inside itself) counts its outermost call only.
    if (!stack.some((s) => s.name === e.name)) t.inclusive += e.dur;
    stack.push(e);
  }
}
const rows = [...totals.entries()].sort((a, b) => b[1].self - a[1].self).slice(0, Number(top));
console.log(`${path}: ${events.length} operator calls, ${(traced / 1e3).toFixed(0)} ms at the top level`);
console.log('operator'.padEnd(44) + 'calls'.padStart(8) + 'self_ms'.padStart(10) + 'self_%'.padStart(8) +
            'incl_ms'.padStart(10));
for (const [name, t] of rows) {
  console.log(name.slice(0, 43).padEnd(44) + String(t.calls).padStart(8) +
              (t.self / 1e3).toFixed(0).padStart(10) + ((100 * t.self) / traced).toFixed(1).padStart(8) +
              (t.inclusive / 1e3).toFixed(0).padStart(10));
}

// The C core compiled to WebAssembly (make view-wasm): the filters on float32 arrays, as the
// host's strapdown._core32 runs them, in a batch or sample by sample. Works in node and in
// the browser (the view page imports it as static/sd_core.mjs).
export const FILTERS = { triad: 0, ekf: 1, ekf_rw: 2, mekf: 3 };

export async function load(bytes) {
  const { instance } = await WebAssembly.instantiate(bytes, {});
  const ex = instance.exports;
  return {
    // t[n], gyr/acc/mag[n*3] (Float32Array), refs [3]: -> { q: Float32Array(n*4), flags: Uint8Array(n) }
    run(filter, t, gyr, acc, mag, accRef, magRef, method = 0) {
      const n = t.length;
      const sizes = [n, 3 * n, 3 * n, 3 * n, 3, 3, 4 * n].map((k) => 4 * k);
      const ptrs = sizes.map((s) => ex.sd_wasm_alloc(s));
      const flagsPtr = ex.sd_wasm_alloc(n);
      const f32 = (p, k) => new Float32Array(ex.memory.buffer, p, k);
      [t, gyr, acc, mag, accRef, magRef].forEach((a, i) => f32(ptrs[i], a.length).set(a));
      const rc = ex.sd_wasm_run(FILTERS[filter], n, ...ptrs.slice(0, 6), method, ptrs[6], flagsPtr);
      const out = { rc, q: f32(ptrs[6], 4 * n).slice(), flags: new Uint8Array(ex.memory.buffer, flagsPtr, n).slice() };
      for (const p of [...ptrs, flagsPtr]) ex.sd_wasm_free(p);
      return out;
    },
    // one filter (ekf, ekf_rw, mekf) stepped sample by sample; refs in the navigation frame
    // (accRef: gravity's direction, [0, 0, -1] NED, [0, 0, 1] ENU). null: refused.
    stepper(filter, accRef, magRef) {
      if (!(filter in FILTERS) || filter === 'triad') return null;
      if (ex.sd_wasm_step_init(FILTERS[filter], ...accRef, ...magRef) !== 0) return null;
      const io = () => new Float32Array(ex.memory.buffer, ex.sd_wasm_io(), 13);
      return {
        filter,
        // gyr rad/s, acc m/s^2, mag (any unit) [3] each, dt s (0 at the first sample; float32
        // as the batch's t[k] - t[k-1]) -> { q: [w, x, y, z] (NaN before init), flags }
        step(gyr, acc, mag, dt) {
          const b = io();
          b.set(gyr, 0); b.set(acc, 3); b.set(mag, 6);
          const flags = ex.sd_wasm_step(dt);
          return { q: Array.from(io().subarray(9, 13)), flags };
        },
      };
    },
  };
}

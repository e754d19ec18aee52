// The C core compiled to WebAssembly (make view-wasm): runs a batch filter on float32
// arrays, as the host's strapdown._core32 does. Works in node and in the browser.
export const FILTERS = { triad: 0, ekf: 1, ekf_rw: 2 };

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
  };
}

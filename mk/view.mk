# strapdown view: the C core for WebAssembly (clang's wasm32 target, wasi-libc's libm;
# Debian: clang lld wasi-libc). Every src/*.c plus the entry points of web/sd_wasm.c,
# float32 as the host's _core32. `make view-wasm` -> build/wasm/sd_core.wasm, copied into
# the package's page (python/strapdown/view/static/sd_core.wasm, not in git), which the
# view serves; `make install` builds it when clang is there (without it the page says
# raw-mode estimation is unavailable), `make test` always.
comma := ,
WASM_CC ?= clang
WASM_SYSROOT_INC ?= /usr/include/wasm32-wasi
WASM_SYSROOT_LIB ?= /usr/lib/wasm32-wasi
WASM_OUT := build/wasm/sd_core.wasm
WASM_PKG := python/strapdown/view/static/sd_core.wasm
WASM_EXPORTS := sd_wasm_run sd_wasm_alloc sd_wasm_free sd_wasm_io sd_wasm_step_init sd_wasm_step

.PHONY: view-wasm view-wasm-if-clang
view-wasm: $(WASM_PKG)

view-wasm-if-clang:
	@if command -v $(WASM_CC) >/dev/null && [ -d $(WASM_SYSROOT_LIB) ]; then $(MAKE) -s view-wasm; \
	else echo "view: no $(WASM_CC)/wasi-libc: the page's raw-mode estimation is unavailable (make sysdeps)"; fi

$(WASM_PKG): $(WASM_OUT)
	cp $< $@

$(WASM_OUT): $(wildcard src/*.c src/*.h) web/sd_wasm.c mk/view.mk
	@mkdir -p $(dir $@)
	$(WASM_CC) --target=wasm32-wasi -std=c99 -O2 -Isrc -isystem $(WASM_SYSROOT_INC) -L$(WASM_SYSROOT_LIB) \
	  -nostartfiles -nodefaultlibs -Wl,--no-entry $(addprefix -Wl$(comma)--export=,$(WASM_EXPORTS)) \
	  -o $@ src/*.c web/sd_wasm.c -lm -lc

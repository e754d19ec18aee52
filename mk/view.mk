# strapdown view: the C core for WebAssembly (clang's wasm32 target, wasi-libc's libm;
# Debian: clang lld wasi-libc). Every src/*.c plus the entry points of web/sd_wasm.c,
# float32 as the host's _core32. `make view-wasm` -> build/wasm/sd_core.wasm.
WASM_CC ?= clang
WASM_SYSROOT_INC ?= /usr/include/wasm32-wasi
WASM_SYSROOT_LIB ?= /usr/lib/wasm32-wasi
WASM_OUT := build/wasm/sd_core.wasm

.PHONY: view-wasm
view-wasm: $(WASM_OUT)

$(WASM_OUT): $(wildcard src/*.c src/*.h) web/sd_wasm.c mk/view.mk
	@mkdir -p $(dir $@)
	$(WASM_CC) --target=wasm32-wasi -std=c99 -O2 -Isrc -isystem $(WASM_SYSROOT_INC) -L$(WASM_SYSROOT_LIB) \
	  -nostartfiles -nodefaultlibs -Wl,--no-entry -Wl,--export=sd_wasm_run -Wl,--export=sd_wasm_alloc \
	  -Wl,--export=sd_wasm_free -o $@ src/*.c web/sd_wasm.c -lm -lc

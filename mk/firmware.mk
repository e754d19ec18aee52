# Firmware for the Arduino Uno (ATmega328P) + SEN-10724, its simavr harness
# and the cycle/size report. Included by the Makefile.
#   make firmware                  sketch against Debian's Arduino core, avr-size
#   make firmware-arduino-builder  same sketch through arduino-builder
#   make hil-harness               build/firmware/hil_sim (simavr, virtual IMU)
#   make firmware-report           build/firmware/report.json (cycles, flash, RAM)
.PHONY: firmware firmware-arduino-builder hil-harness firmware-report

AVR_CORE_DIR ?= /usr/share/arduino/hardware/arduino/avr
# Images (each in its own directory). Default: mekf, the recommended filter,
# alone and its default mode (all three filters with the calibration code do
# not fit the Uno's 32,256 B beside the bootloader: docs/firmware.md);
# FW_VARIANT=paper: the paper's ekf + ekf_rw (ekf its default mode);
# FW_VARIANT=ekf or ekf_rw: that filter alone; FW_VARIANT=all: the three
# (ld reports by how much it overflows the flash).
FW_VARIANT ?=
ifeq ($(FW_VARIANT),)
FW_DEFS := -DFW_WITH_MEKF -DFW_NO_EKF -DFW_NO_EKF_RW
else ifeq ($(FW_VARIANT),paper)
FW_DEFS :=
else ifeq ($(FW_VARIANT),ekf)
FW_DEFS := -DFW_NO_EKF_RW
else ifeq ($(FW_VARIANT),ekf_rw)
FW_DEFS := -DFW_NO_EKF
else ifeq ($(FW_VARIANT),all)
FW_DEFS := -DFW_WITH_MEKF
else
$(error FW_VARIANT=$(FW_VARIANT): one of paper, ekf, ekf_rw, all (or none: mekf))
endif
FW_DIR := build/firmware$(if $(FW_VARIANT),-$(FW_VARIANT))
# objects built with other defines (an older checkout, a command-line FW_DEFS) are
# stale: the rules only see source changes, so the defines are kept beside them
ifneq ($(filter firmware firmware-report hil-harness,$(MAKECMDGOALS))$(if $(MAKECMDGOALS),,all),)
$(shell mkdir -p $(FW_DIR) && (echo '$(FW_DEFS)' | cmp -s - $(FW_DIR)/.defs || \
	(rm -rf $(FW_DIR)/obj $(FW_DIR)/core.a $(FW_DIR)/*.elf; echo '$(FW_DEFS)' > $(FW_DIR)/.defs)))
endif
FW_SKETCH := examples/strapdown_imu
FW_ELF := $(FW_DIR)/strapdown_imu.elf
FW_BENCH := $(FW_DIR)/bench.elf
HIL_SIM := $(FW_DIR)/hil_sim

AVR_CC := avr-gcc
AVR_CXX := avr-g++
AVR_MCU := -mmcu=atmega328p -DF_CPU=16000000L -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR
AVR_ARCH := $(AVR_MCU) $(FW_DEFS)
# -mcall-prologues: shared register save/restore, -1.4 KB flash for +0.2 % cycles;
# -mrelax: the linker shortens calls/jumps in reach to rcall/rjmp (~-250 B)
# -mstrict-X -fno-move-loop-invariants -fno-split-wide-types: the usual AVR
# size flags (no pointer arithmetic on X, no hoisted 4-byte temporaries that
# spill; -480 B here)
AVR_SIZE := -mstrict-X -fno-move-loop-invariants -fno-split-wide-types
AVR_OPT := -Os -g -ffunction-sections -fdata-sections -flto -mcall-prologues -mrelax $(AVR_SIZE)
# Wire is not built: the sketch has its own polling TWI master (twi_master.c)
AVR_INC := -I$(AVR_CORE_DIR)/cores/arduino -I$(AVR_CORE_DIR)/variants/standard \
	-Isrc -I$(FW_SKETCH)
# the core's own files are not warning-clean: built with the Arduino IDE's -w
AVR_CFLAGS_ARD := $(AVR_ARCH) $(AVR_OPT) -w -std=gnu11 $(AVR_INC)
AVR_CFLAGS := $(AVR_ARCH) $(AVR_OPT) -Wall -Wextra -pedantic -std=c99 $(AVR_INC)
AVR_CXXFLAGS := $(AVR_ARCH) $(AVR_OPT) -Wall -std=gnu++11 -fpermissive -fno-exceptions \
	-fno-threadsafe-statics -DDECIMAL_DIG=9 $(AVR_INC)
AVR_LDFLAGS := $(AVR_ARCH) -Os -flto -mcall-prologues $(AVR_SIZE) -mrelax -fuse-linker-plugin -Wl,--gc-sections

ARD_C := $(wildcard $(AVR_CORE_DIR)/cores/arduino/*.c)
ARD_CXX := $(wildcard $(AVR_CORE_DIR)/cores/arduino/*.cpp)
ARD_S := $(wildcard $(AVR_CORE_DIR)/cores/arduino/*.S)
ARD_OBJ := $(patsubst $(AVR_CORE_DIR)/%,$(FW_DIR)/obj/ard/%.o,$(ARD_C) $(ARD_CXX) $(ARD_S))
CORE_SRC := $(wildcard src/*.c)
CORE_OBJ := $(CORE_SRC:%=$(FW_DIR)/obj/%.o)
SKETCH_C := $(wildcard $(FW_SKETCH)/*.c)
SKETCH_CXX := $(wildcard $(FW_SKETCH)/*.cpp)
SKETCH_OBJ := $(SKETCH_C:%=$(FW_DIR)/obj/%.o) $(SKETCH_CXX:%=$(FW_DIR)/obj/%.o) \
	$(FW_DIR)/obj/$(FW_SKETCH)/strapdown_imu.ino.o
CORE_HDR := $(wildcard src/*.h) $(wildcard $(FW_SKETCH)/*.h)

$(FW_DIR)/obj/ard/%.c.o: $(AVR_CORE_DIR)/%.c
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS_ARD) -c $< -o $@
$(FW_DIR)/obj/ard/%.cpp.o: $(AVR_CORE_DIR)/%.cpp
	@mkdir -p $(dir $@)
	$(AVR_CXX) $(AVR_CXXFLAGS) -w -c $< -o $@
$(FW_DIR)/obj/ard/%.S.o: $(AVR_CORE_DIR)/%.S
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_ARCH) -x assembler-with-cpp $(AVR_INC) -c $< -o $@
$(FW_DIR)/obj/%.c.o: %.c $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -c $< -o $@
$(FW_DIR)/obj/%.cpp.o: %.cpp $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CXX) $(AVR_CXXFLAGS) -Wextra -c $< -o $@
# the .ino is C++ with Arduino.h in front (all functions declared before use)
$(FW_DIR)/obj/%.ino.o: %.ino $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(AVR_CXX) $(AVR_CXXFLAGS) -Wextra -x c++ -include Arduino.h -c $< -o $@

# the Arduino core as an archive (as the IDE does): only the objects the
# sketch needs are linked, so unused global constructors cost no flash
$(FW_DIR)/core.a: $(ARD_OBJ)
	rm -f $@
	avr-gcc-ar rcs $@ $^

$(FW_ELF): $(CORE_OBJ) $(SKETCH_OBJ) $(FW_DIR)/core.a
	$(AVR_CC) $(AVR_LDFLAGS) -o $@ $(CORE_OBJ) $(SKETCH_OBJ) $(FW_DIR)/core.a -lm
	avr-objcopy -O ihex -R .eeprom $@ $(@:.elf=.hex)

# an image that links (32 KB) but leaves no room for the Uno's 512 B
# bootloader fails here, with the excess
FW_FLASH_MAX ?= 32256
firmware: $(FW_ELF)
	@avr-size $(FW_ELF)
	@avr-size $(FW_ELF) | awk -v max=$(FW_FLASH_MAX) 'NR==2 {printf "flash %d bytes (of %d), static RAM %d bytes (of 2048)\n", $$1+$$2, max, $$2+$$3; \
		if ($$1+$$2 > max) {printf "flash over the %d B beside the bootloader by %d bytes\n", max, $$1+$$2-max > "/dev/stderr"; exit 1}}'

# The same sketch through arduino-builder (the IDE's build): the repository
# is the library; its library.properties and src/ are copied in as
# libraries/Strapdown (a copy, not a link: no loop of the repository in build/).
FW_AB := $(FW_DIR)/arduino-builder
# the IDE's own -Os -flto plus the size flags and the image's defines of the
# make build. Debian's
# arduino-builder keeps its ctags recipe (tools.ctags.*, run on the sketch to
# generate prototypes) in /usr/share/arduino-builder/platform.txt, which is read
# only as a -hardware folder: without it, "ctags pattern is missing". The
# recipe runs /usr/bin/arduino-ctags (package arduino-ctags).
AB_FLAGS := -mcall-prologues -mrelax $(AVR_SIZE)
firmware-arduino-builder:
	@test -x /usr/bin/arduino-ctags || { echo "arduino-builder needs arduino-ctags: apt-get install arduino-ctags"; exit 1; }
	@rm -rf $(FW_AB)/libraries
	@mkdir -p $(FW_AB)/build $(FW_AB)/libraries/Strapdown $(FW_AB)/sketch/strapdown_imu
	cp -r library.properties src $(FW_AB)/libraries/Strapdown/
	cp $(FW_SKETCH)/*.ino $(FW_SKETCH)/*.h $(FW_SKETCH)/*.c $(FW_SKETCH)/*.cpp $(FW_AB)/sketch/strapdown_imu/
	arduino-builder -compile -hardware /usr/share/arduino/hardware -hardware /usr/share/arduino-builder -tools /usr/bin \
		-libraries $(CURDIR)/$(FW_AB)/libraries -fqbn arduino:avr:uno \
		-prefs="compiler.cpp.extra_flags=-DDECIMAL_DIG=9 $(AB_FLAGS) $(FW_DEFS)" \
		-prefs="compiler.c.extra_flags=$(AB_FLAGS) $(FW_DEFS)" -prefs="compiler.c.elf.extra_flags=-lm $(AB_FLAGS)" \
		-build-path $(CURDIR)/$(FW_AB)/build $(FW_AB)/sketch/strapdown_imu/strapdown_imu.ino
	@avr-size $(FW_AB)/build/strapdown_imu.ino.elf

# Bench ELF: the mode table and the core timed between marker calls,
# interrupts off (no Arduino core: nothing else runs); the paper's two modes
# (their image's table), whatever the image of this directory
$(FW_BENCH): sim/hil/bench_main.c sim/hil/bench_ids.h $(FW_SKETCH)/modes.c $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(FW_DIR)
	$(AVR_CC) $(AVR_MCU) $(AVR_OPT) -Wall -Wextra -std=c99 \
		-Isrc -I$(FW_SKETCH) -Isim/hil -Wl,--gc-sections -o $@ \
		sim/hil/bench_main.c $(FW_SKETCH)/modes.c $(CORE_SRC) -lm

# the same bench for the mekf mode (the default image's table)
FW_BENCH_MEKF := $(FW_DIR)/bench_mekf.elf
$(FW_BENCH_MEKF): sim/hil/bench_main.c sim/hil/bench_ids.h $(FW_SKETCH)/modes.c $(CORE_SRC) $(CORE_HDR)
	@mkdir -p $(FW_DIR)
	$(AVR_CC) $(AVR_MCU) $(AVR_OPT) -DBENCH_MEKF -DFW_WITH_MEKF -DFW_NO_EKF -DFW_NO_EKF_RW \
		-Wall -Wextra -std=c99 -Isrc -I$(FW_SKETCH) -Isim/hil -Wl,--gc-sections -o $@ \
		sim/hil/bench_main.c $(FW_SKETCH)/modes.c $(CORE_SRC) -lm

HIL_SRC := $(wildcard sim/hil/*.c)
HIL_SRC := $(filter-out sim/hil/bench_main.c,$(HIL_SRC))
$(HIL_SIM): $(HIL_SRC) $(wildcard sim/hil/*.h) src/sd_protocol.c src/sd_protocol.h
	@mkdir -p $(FW_DIR)
	$(CC) -std=gnu99 -O2 -g -Wall -Wextra -Isrc $(shell pkg-config --cflags simavr) -o $@ \
		$(HIL_SRC) src/sd_protocol.c $(shell pkg-config --libs simavr) -lelf -lm

hil-harness: $(HIL_SIM)

firmware-report: $(FW_ELF) $(FW_BENCH) $(FW_BENCH_MEKF) $(HIL_SIM)
	$(HIL_SIM) --bench $(FW_BENCH) > $(FW_DIR)/bench_cycles.json
	$(HIL_SIM) --bench $(FW_BENCH_MEKF) > $(FW_DIR)/bench_cycles_mekf.json
	python3 sim/hil/report.py --elf $(FW_ELF) --cycles $(FW_DIR)/bench_cycles.json \
		--cycles $(FW_DIR)/bench_cycles_mekf.json -o $(FW_DIR)/report.json

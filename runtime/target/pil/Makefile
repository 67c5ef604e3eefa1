# Makefile - the processor-in-the-loop firmware (sbtwr pil), built from the generated C the
# way a user builds it: the documented make fragment (generated/c/example/sbtwr.mk), float,
# -O2, for the Cortex-M4F. Run by sbtwr.target.pil_build in a build folder holding
# pil_config.h:  make -f <this> SBTWR_DIR=<generated/c>
CC := arm-none-eabi-gcc
PIL_DIR := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
TARGET_DIR := $(abspath $(PIL_DIR)/..)

include $(SBTWR_DIR)/example/sbtwr.mk

M4 := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
# -ffp-contract=off: no fused multiply-add, so the chip rounds as the host build does
CFLAGS := $(M4) -O2 -ffp-contract=off -fstack-usage -ffunction-sections -fdata-sections
# the output stage and the motors unit (the wheel rates) beside the fragment's objects
LIB_OBJS := $(sort $(SBTWR_OBJS) $(SBTWR_BUILD)/sbtwr_drive.o $(SBTWR_BUILD)/sbtwr_motors.o)
APP_OBJS := $(SBTWR_BUILD)/pil_app.o $(SBTWR_BUILD)/pil_main.o $(SBTWR_BUILD)/startup.o

firmware.elf: $(LIB_OBJS) $(APP_OBJS)
	$(CC) $(M4) -O2 -nostartfiles --specs=rdimon.specs -Wl,--gc-sections \
	    -T$(TARGET_DIR)/mps2_an386.ld -Wl,-Map=firmware.map $^ $(SBTWR_LDLIBS) -o $@

$(SBTWR_BUILD)/pil_%.o: $(PIL_DIR)/pil_%.c $(PIL_DIR)/pil_app.h $(PIL_DIR)/pil_semihost.h pil_config.h
	@mkdir -p $(@D)
	$(CC) $(SBTWR_CFLAGS) -I. $(CFLAGS) -Wall -Wextra -c $< -o $@

$(SBTWR_BUILD)/startup.o: $(TARGET_DIR)/startup.c
	@mkdir -p $(@D)
	$(CC) $(M4) -O2 -std=c99 -Wall -Wextra -c $< -o $@

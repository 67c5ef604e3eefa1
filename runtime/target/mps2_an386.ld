/*
 * Linker script for the Arm MPS2 AN386 (Cortex-M4F) as emulated by
 * `qemu-system-arm -M mps2-an386`.
 *
 *   0x00000000  4 MB ZBT SSRAM1  -> code + read-only data ("FLASH"), boots from here
 *   0x21000000 16 MB PSRAM       -> .data, .bss, heap, stack ("RAM")
 *
 * PSRAM is QEMU's machine RAM, so semihosting SYS_HEAPINFO also reports it.
 * .data has its load address in FLASH and is copied to RAM by startup.c,
 * exactly as on real hardware.
 */

MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   (rwx) : ORIGIN = 0x21000000, LENGTH = 16M
}

ENTRY(Reset_Handler)

/* Reserved for the main stack (bytes); the heap may use everything below it. */
__stack_size = DEFINED(__stack_size) ? __stack_size : 0x10000;

SECTIONS
{
  .text :
  {
    KEEP(*(.vectors))          /* must be first: the core reads SP/PC from address 0 */
    *(.text .text.*)
    *(.rodata .rodata.*)
    KEEP(*(.init))             /* crti/crtn style hooks used by newlib's __libc_init_array */
    KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH

  /* Unwind tables pulled in from libgcc/newlib objects. */
  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > FLASH

  /* Constructor/destructor tables walked by __libc_init_array / __libc_fini_array. */
  .preinit_array :
  {
    PROVIDE_HIDDEN(__preinit_array_start = .);
    KEEP(*(.preinit_array*))
    PROVIDE_HIDDEN(__preinit_array_end = .);
  } > FLASH
  .init_array :
  {
    PROVIDE_HIDDEN(__init_array_start = .);
    KEEP(*(SORT(.init_array.*)))
    KEEP(*(.init_array*))
    PROVIDE_HIDDEN(__init_array_end = .);
  } > FLASH
  .fini_array :
  {
    PROVIDE_HIDDEN(__fini_array_start = .);
    KEEP(*(SORT(.fini_array.*)))
    KEEP(*(.fini_array*))
    PROVIDE_HIDDEN(__fini_array_end = .);
  } > FLASH

  .data : ALIGN(4)
  {
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(4)
  {
    __bss_start__ = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM

  /* Heap starts here; newlib's _sbrk (librdimon) grows it towards the stack pointer. */
  . = ALIGN(8);
  PROVIDE(end = .);
  PROVIDE(__end__ = .);

  __StackTop   = ORIGIN(RAM) + LENGTH(RAM);
  __StackLimit = __StackTop - __stack_size;
  ASSERT(__StackLimit >= end, "RAM overflow: .data + .bss do not leave room for the stack")

  /* Debug sections keep their default placement; drop nothing else silently. */
}

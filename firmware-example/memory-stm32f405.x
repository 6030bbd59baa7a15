/* memory.x for an STM32F405 board (1 MiB flash, 128 KiB SRAM, 64 KiB CCM) with the
 * part's own map (QIPP_MEMORY_X=memory-stm32f405.x, feature `ccm`): flash at
 * 0x0800_0000, SRAM1+SRAM2 at 0x2000_0000, CCM (core-coupled, data only) at
 * 0x1000_0000. memory-netduinoplus2.x is the same layout for QEMU 7.2, which has no
 * CCM at 0x1000_0000. The planner's tree (`.ccmram`, see src/lib.rs) lives in CCM; the
 * drone, the other statics and the stack in SRAM.
 */
MEMORY
{
  FLASH  : ORIGIN = 0x08000000, LENGTH = 896K
  /* The key page (qipp_core::wire::key_page): sector 11 of the flash the mission key is
   * provisioned into at flash time (README: Provisioning the mission key), apart from
   * the program so that reflashing the firmware keeps it. The firmware reads it at
   * __keypage and refuses to fly without a valid key. */
  KEYPAGE : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM    : ORIGIN = 0x20000000, LENGTH = 128K
  CCMRAM : ORIGIN = 0x10000000, LENGTH = 64K
}

/* Not zeroed by cortex-m-rt: src/lib.rs writes the tree before it hands it out.
 * Before .bss (not after .uninit): cortex-m-rt takes the end of the statics from the
 * location counter after .uninit, which must stay in RAM. */
__keypage = ORIGIN(KEYPAGE);

SECTIONS
{
  .ccmram (NOLOAD) : ALIGN(8)
  {
    __sccmram = .;
    *(.ccmram .ccmram.*);
    . = ALIGN(8);
    __eccmram = .;
  } > CCMRAM
} INSERT BEFORE .bss;

/* memory.x for the STM32F405 (netduinoplus2: 1 MiB flash, 128 KiB SRAM, 64 KiB CCM)
 * as QEMU 7.2 emulates it (QIPP_MEMORY_X=memory-netduinoplus2.x, feature `ccm`; see
 * run-netduinoplus2.sh). The part's map: flash at 0x0800_0000, SRAM1+SRAM2 (128 KiB)
 * at 0x2000_0000, CCM (64 KiB, core-coupled, data only) at 0x1000_0000. QEMU 7.2
 * models the SoC's RAM as one 192 KiB block at 0x2000_0000 and has nothing at
 * 0x1000_0000, so here the 64 KiB CCM region sits right after the 128 KiB of SRAM, at
 * 0x2002_0000: the same two regions of the same sizes, so a drone that outgrows either
 * is a link error, as it is on the part (memory-stm32f405.x has the part's CCM
 * address). The planner's tree (`.ccmram`, see src/lib.rs) lives in CCM; the drone,
 * the other statics and the stack in SRAM.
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
  CCMRAM : ORIGIN = 0x20020000, LENGTH = 64K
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

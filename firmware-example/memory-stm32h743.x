/* STM32H743ZITx (e.g. NUCLEO-H743ZI2): 2 MiB flash in two banks, and RAM in several
 * regions: DTCM 128 KiB at 0x2000_0000, AXI SRAM 512 KiB at 0x2400_0000, SRAM1-3
 * 288 KiB at 0x3000_0000, SRAM4 64 KiB at 0x3800_0000. The drone (one static of about
 * 370 KiB) needs the AXI SRAM; the stack goes there too (at its top, as under QEMU).
 * Build with `QIPP_MEMORY_X=memory-stm32h743.x` (build.rs copies it to $OUT_DIR/memory.x).
 */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1920K
  /* The key page (qipp_core::wire::key_page): the flash sector the mission key is
   * provisioned into at flash time (README: Provisioning the mission key), apart from
   * the program so that reflashing the firmware keeps it. The firmware reads it at
   * __keypage and refuses to fly without a valid key. */
  KEYPAGE : ORIGIN = 0x081E0000, LENGTH = 128K
  RAM   : ORIGIN = 0x24000000, LENGTH = 512K
}

__keypage = ORIGIN(KEYPAGE);

/* STM32H743ZITx (e.g. NUCLEO-H743ZI2): 2 MiB flash in two banks, and RAM in several
 * regions: DTCM 128 KiB at 0x2000_0000, AXI SRAM 512 KiB at 0x2400_0000, SRAM1-3
 * 288 KiB at 0x3000_0000, SRAM4 64 KiB at 0x3800_0000. The drone (one static of about
 * 370 KiB) needs the AXI SRAM; the stack goes there too (at its top, as under QEMU).
 * Build with `QIPP_MEMORY_X=memory-stm32h743.x` (build.rs copies it to $OUT_DIR/memory.x).
 */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 2M
  RAM   : ORIGIN = 0x24000000, LENGTH = 512K
}

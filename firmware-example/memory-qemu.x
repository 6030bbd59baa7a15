/* memory.x for QEMU's mps2-an500 (Cortex-M7), sized like an STM32H743; build.rs copies
 * it to $OUT_DIR/memory.x (the default; QIPP_MEMORY_X picks another layout). There is
 * deliberately no memory.x in this directory: the linker would find it before the
 * copy and the layout could not be switched.
 *
 *
 * QEMU (hw/arm/mps2.c, AN385/AN386/AN500 images): ZBT SSRAM1, 4 MiB at 0x0000_0000,
 * where the vector table is loaded (it stands in for flash here), and ZBT SSRAM2&3,
 * 4 MiB at 0x2000_0000. We use only 2 MiB of the first (the H743's flash, its last 128 KiB sector the key page) and 160 KiB
 * of the second: the RAM budget of the paper-sized drone (`Drone<Paper>`, statics plus
 * stack), so a drone that grows past it is a link error here, and a stack that grows
 * into the statics is caught by the firmware's painted-stack check, not a surprise on
 * the part. For an STM32H743ZITx build with
 * QIPP_MEMORY_X=memory-stm32h743.x (FLASH at 0x0800_0000, RAM = AXI SRAM at
 * 0x2400_0000); see README.md.
 */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1920K
  /* The key page (qipp_core::wire::key_page): the flash sector the mission key is
   * provisioned into at flash time (README: Provisioning the mission key), apart from
   * the program so that reflashing the firmware keeps it. The firmware reads it at
   * __keypage and refuses to fly without a valid key. */
  KEYPAGE : ORIGIN = 0x001E0000, LENGTH = 128K
  RAM   : ORIGIN = 0x20000000, LENGTH = 160K
  /* mps2's PSRAM (16 MiB at 0x6000_0000): the drone's journal in feature `reboot`,
   * standing in for an external NOR flash. Not in the ELF's loaded image, so a reset
   * (which reloads the image) leaves it as it was. */
  LOGFLASH : ORIGIN = 0x60000000, LENGTH = 64K
}

__keypage = ORIGIN(KEYPAGE);

SECTIONS
{
  .logflash (NOLOAD) : ALIGN(4096)
  {
    *(.logflash .logflash.*);
  } > LOGFLASH
} INSERT BEFORE .bss;

/* QEMU's mps3-an547 (Cortex-M55, the SSE-300): the core boots Secure with its vector table at 0
   (QEMU's init-svtor), the 512 KiB ITCM, used as flash; the 512 KiB DTCM at 0x20000000 as RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 512K
}

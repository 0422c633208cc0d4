/* QEMU's mps2-an505 (Cortex-M33, the IoT Kit): the core boots Secure with its vector table at
   0x10000000 (QEMU's init-svtor), the Secure alias of SSRAM1's 4 MiB, used as flash; SSRAM2/3's
   4 MiB at their Secure alias 0x38000000 as RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x10000000, LENGTH = 4M
  RAM   : ORIGIN = 0x38000000, LENGTH = 4M
}

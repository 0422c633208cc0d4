/* QEMU's mps2-an385, mps2-an386 and mps2-an500 (one map): 4 MiB of SSRAM1 at 0 as flash, 4 MiB
   of SSRAM2/3 at 0x20000000 as RAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}

/* STM32H743ZI (NUCLEO-H743ZI): 2 MiB of flash at 0x08000000.

   RAM is the 128 KiB DTCM at 0x20000000, not the 512 KiB AXI SRAM at 0x24000000: the DTCM is
   tightly coupled to the Cortex-M7 (zero wait states at the full core clock, no bus matrix in
   between, no data cache to miss or to maintain), so the controller's step, its state and its
   stack run at a deterministic speed. DMA1/DMA2 cannot reach the DTCM; this program uses no DMA.
   Everything (statics, the 1 KiB decoder and frame buffers, the stack) fits it many times. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 2048K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}

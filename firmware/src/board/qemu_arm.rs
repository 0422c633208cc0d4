//! What QEMU's Cortex-M boards share, whatever their devices: the end of the program through
//! semihosting, the unmasking of a device interrupt by its number, and the handler of the
//! interrupts the firmware never enables (the slots of the vector table below its UART's).

/// Ends the program (QEMU exits with the status); on a board with no debugger, sleeps.
pub fn exit(success: bool) -> ! {
    use cortex_m_semihosting::debug;
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    loop {
        cortex_m::asm::wfi();
    }
}

#[derive(Clone, Copy)]
struct Irq(u16);

// SAFETY: `unmask` makes an `Irq` only of a number its caller vouches for.
unsafe impl cortex_m::interrupt::InterruptNumber for Irq {
    fn number(self) -> u16 {
        self.0
    }
}

/// Unmasks device interrupt `irq` at the NVIC.
///
/// # Safety
/// `irq` exists on this board, and its handler in the board's vector table may run from now on.
pub unsafe fn unmask(irq: u16) {
    // SAFETY: the caller's.
    unsafe { cortex_m::peripheral::NVIC::unmask(Irq(irq)) };
}

/// An interrupt the firmware never enables.
pub extern "C" fn unused() {}

//! The system allocator's side of a build that holds much at once (the tiled build): the
//! memory its phases freed handed back to the system between them.

/// Hands the memory freed so far back to the system where the allocator keeps it: glibc's
/// malloc keeps freed blocks of each thread's arena resident for reuse (the tile builds' and
/// the merge's on every thread of the pool), so that the next phase's allocations, made on
/// other threads or of other sizes, add to the resident memory instead of reusing it.
/// Elsewhere it does nothing.
pub(crate) fn release_freed() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only returns free memory of the allocator's own to the system.
    unsafe {
        libc::malloc_trim(0);
    }
}

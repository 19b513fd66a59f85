// What the radix sort's kernels share (radix_histogram, and the scatters
// radix_scatter, radix_scatter_subgroup and radix_scatter_serial): the keys
// per block and the pass's parameters.
// Twin: prims::sort (BLOCK, RadixParams).

const BLOCK: u32 = 4096u;

struct RadixParams {
    // Keys in this piece.
    n: u32,
    shift: u32,
    // Blocks in this piece.
    n_blocks: u32,
    // Digit mask: 0xff, or fewer bits on a last pass of a shorter key.
    mask: u32,
    // This piece and how many there are.
    piece: u32,
    n_pieces: u32,
    // The scatter's output window (global key index, length).
    out_first: u32,
    out_len: u32,
}

// Whether a digit's run [start, end) of the whole output (the scanned
// totals) holds keys and meets the scatter's output window.
fn radix_run_meets_window(p: RadixParams, start: u32, end: u32) -> bool {
    return start < end && start < p.out_first + p.out_len && end > p.out_first;
}

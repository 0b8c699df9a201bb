"""Shared test helpers."""


def on_one_and_two_threads(fn):
    """[fn() on 1 numba thread, fn() on 2 (or as many as numba has)]; the thread count is
    restored afterwards. For the kernels' promise that the thread count changes no bit."""
    import numba

    saved = numba.get_num_threads()
    out = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            out.append(fn())
    finally:
        numba.set_num_threads(saved)
    return out

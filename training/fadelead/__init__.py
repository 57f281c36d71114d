"""FadeLead training (training/README.md)."""
import os


def blas_threads_from_argv(argv):
    """OpenBLAS reads OPENBLAS_NUM_THREADS once, when torch loads it, and torch.set_num_threads
    does not reach it: so a CLI's --threads T is copied there before torch is imported (default
    1, the CLIs' default), and a run's thread count is the one it asked for."""
    threads = "1"
    for i, arg in enumerate(argv):
        if arg == "--threads" and i + 1 < len(argv):
            threads = argv[i + 1]
        elif arg.startswith("--threads="):
            threads = arg.split("=", 1)[1]
    os.environ.setdefault("OPENBLAS_NUM_THREADS", threads)

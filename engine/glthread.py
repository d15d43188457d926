"""One thread for all of the extension's moderngl work inside Blender.

The headless GL context (``gpu/context.py``) is current in the thread that created it, and EGL lets a context
be current in one thread at a time. Blender calls the engine from several threads (final renders from a
render job thread, the viewport and operators from the main thread, where Blender's own GL context is
current, and a GLX context there even refuses an EGL context being made current beside it). So every GL call
of the engine, viewport and operators runs here: :func:`run_gl` hands a function to the thread and waits for
its result (the caller blocks, the GIL is released while it waits).

The thread lives until the process exits (a context current in a finished thread cannot be made current in
another, so it is not restarted when the extension is disabled and enabled again); it is stopped at exit,
because a GL thread still alive when Blender shuts down hangs the process (measured with the bpy module).
"""

from __future__ import annotations

import atexit
import queue
import threading
import traceback

_lock = threading.Lock()
_thread: _GLThread | None = None
_waiting = 0  # callers of run_gl waiting for their function (a final render, an operator)


class _GLThread(threading.Thread):
    def __init__(self):
        super().__init__(name="pyramid-gl", daemon=True)
        self.jobs: queue.Queue = queue.Queue()

    def run(self):
        while True:
            job = self.jobs.get()
            if job is None:
                return
            fn, box, done = job
            if box is None:  # submit(): nobody waits; the function reports its own failures
                try:
                    fn()
                except BaseException:  # noqa: BLE001 - the thread must outlive a failed job
                    traceback.print_exc()
                continue
            try:
                box.append((True, fn()))
            except BaseException as exc:  # noqa: BLE001 - handed to the caller, which re-raises it
                box.append((False, exc))
            done.set()


def in_gl_thread() -> bool:
    """True when called from the GL thread (work can then run directly)."""
    return threading.current_thread() is _thread


def stopped() -> bool:
    """True once the thread has stopped (Blender is exiting: GL objects go with the process)."""
    return _thread is not None and not _thread.is_alive()


def _running_thread() -> _GLThread:
    global _thread
    with _lock:
        if _thread is None:
            _thread = _GLThread()
            _thread.start()
        thread = _thread
    if not thread.is_alive():
        raise RuntimeError("the Pyramid GL thread has stopped (Blender is exiting)")
    return thread


def submit(fn):
    """Queue ``fn()`` to run in the GL thread after the work queued before it, and return at once (the
    viewport's work, which must not hold Blender's UI thread). Its result is dropped; ``fn`` handles its own
    failures (an exception that escapes is printed)."""
    _running_thread().jobs.put((fn, None, None))


def others_waiting() -> bool:
    """True while a caller of :func:`run_gl` waits for its function: the viewport's long passes stop
    between their bands and resume after it, so a final render (F12, and its Esc) does not wait for them."""
    return _waiting > 0


def run_gl(fn):
    """Run ``fn()`` in the GL thread and return its result (exceptions are re-raised here)."""
    global _waiting
    if in_gl_thread():
        return fn()
    thread = _running_thread()
    box: list = []
    done = threading.Event()
    with _lock:
        _waiting += 1
    try:
        thread.jobs.put((fn, box, done))
        done.wait()
    finally:
        with _lock:
            _waiting -= 1
    ok, value = box[0]
    if not ok:
        raise value
    return value


def stop():
    """Stop the GL thread after the work queued so far (at exit)."""
    with _lock:
        thread = _thread
    if thread is not None and thread.is_alive():
        thread.jobs.put(None)
        thread.join(timeout=10.0)


atexit.register(stop)

"""The one error type the add-on's logic raises, and the one place that turns
any failure of an operator into a one-line Blender report."""

from __future__ import annotations

import functools


class EcoatError(Exception):
    """A problem a user can act on; the message names the file and what is wrong."""


def reported(method):
    """An operator's execute, invoke or modal whose failures become one
    ERROR report and CANCELLED, never a traceback: an EcoatError as its
    message, anything else as an unexpected failure naming its type. An
    operator's `_after_failure()`, if it has one, then stops its timers and
    jobs. (Blender counts the method's arguments, so the wrapper has them.)"""

    def guarded(self, call):
        try:
            return call()
        except EcoatError as e:
            message = str(e)
        except Exception as e:  # never let an exception reach Blender
            message = f"unexpected failure: {type(e).__name__}: {e}"
        self.report({"ERROR"}, message if message.startswith("ecoat: ") else f"ecoat: {message}")
        cleanup = getattr(self, "_after_failure", None)
        if cleanup is not None:
            try:
                cleanup()
            except Exception as e:  # a failing cleanup must not hide the report
                print(f"ecoat: cleanup after a failure failed: {e}")
        return {"CANCELLED"}

    if method.__code__.co_argcount == 2:

        @functools.wraps(method)
        def execute(self, context):
            return guarded(self, lambda: method(self, context))

        return execute

    @functools.wraps(method)
    def handler(self, context, event):
        return guarded(self, lambda: method(self, context, event))

    return handler

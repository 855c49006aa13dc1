"""The one runner of the add-on's background jobs in the UI: a timer, Blender's
progress indicator, and Esc to cancel (packing on Assign, Refresh Coating
Library, Import Captures).

An operator mixes in ``ModalJob`` before ``bpy.types.Operator``, starts its
work, returns ``self.start_job(context, interval)`` from invoke or execute,
and implements:

- ``job_step(context)``: advance or poll the work; the fraction done (0 to 1),
  or None when it is finished;
- ``job_finish(context)``: its result, once ``job_step`` said it is finished;
- ``job_cancel(context)``: stop the work (Esc, or a failure of the operator);
- ``cancel_message``: what Esc reports.
"""

from __future__ import annotations

import bpy

from .errors import reported


class ModalJob:
    cancel_message = "ecoat: cancelled"
    _timer = None

    def start_job(self, context, interval: float) -> set[str]:
        wm = context.window_manager
        wm.progress_begin(0, 100)
        self._timer = wm.event_timer_add(interval, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def stop_job(self) -> None:
        """Removes the timer and the progress indicator (once)."""
        if self._timer is not None:
            wm = bpy.context.window_manager
            wm.event_timer_remove(self._timer)
            self._timer = None
            wm.progress_end()

    @reported
    def modal(self, context, event):
        if event.type == "ESC":
            self.job_cancel(context)
            self.stop_job()
            self.report({"WARNING"}, self.cancel_message)
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        fraction = self.job_step(context)
        if fraction is not None:
            context.window_manager.progress_update(int(100 * fraction))
            return {"PASS_THROUGH"}
        self.stop_job()
        return self.job_finish(context)

    def _after_failure(self) -> None:
        """errors.reported calls this when the operator fails."""
        try:
            self.job_cancel(bpy.context)
        finally:
            self.stop_job()

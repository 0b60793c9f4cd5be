"""MeshCat views: live on 127.0.0.1, or a self-contained HTML replay."""

from smc_pin.viz.viewer import LiveViewer, RobotScene, record_html, write_html


def show(robot, q, q_ref=None, m_p=None, **kwargs):  # type: ignore[no-untyped-def]
    """Open a live viewer showing ``robot`` at ``q``; returns it (call ``close()`` when done)."""
    viewer = LiveViewer(robot, **kwargs)
    viewer.show(q, q_ref, m_p)
    return viewer


def record(robot, log, **kwargs):  # type: ignore[no-untyped-def]
    """The HTML replay of a run log as a string (see :func:`record_html`)."""
    return record_html(robot, log, **kwargs)


__all__ = ["LiveViewer", "RobotScene", "record", "record_html", "show", "write_html"]

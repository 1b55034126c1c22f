"""The supervisor shell's RViz view: its state -> visualization_msgs/MarkerArray."""

from __future__ import annotations

from geometry_msgs.msg import Vector3

from quadftc_ros.nodes.msgs.stamps import time_to_msg

__all__ = ['aela_markers', 'supervisor_markers']


def aela_markers(t: float, *, site=None, site_radius: float = 0.0, path=None,
                 candidates=(), mode: str = '', frame_id: str = 'map'):
    """Supervisor state -> visualization_msgs/MarkerArray for /aela/markers.

    Markers (namespace 'aela'): id 0 the chosen site (a flat cylinder whose radius is the
    required clearance [m]; DELETE when there is none), id 1 the planned path (LINE_STRIP
    through ``path`` N x 3 [m, map]), id 2 the tracked candidates (SPHERE_LIST), id 3 the
    mode as text above the site.
    """
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    stamp = time_to_msg(t)

    def marker(mid: int, kind: int) -> Marker:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns = 'aela'
        m.id = mid
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        return m

    out = MarkerArray()
    site_marker = marker(0, Marker.CYLINDER)
    if site is None:
        site_marker.action = Marker.DELETE
    else:
        site_marker.pose.position = Point(x=float(site[0]), y=float(site[1]),
                                          z=float(site[2]) + 0.01)
        diameter = 2.0 * max(float(site_radius), 0.05)
        site_marker.scale = Vector3(x=diameter, y=diameter, z=0.02)
        site_marker.color = ColorRGBA(r=0.1, g=0.9, b=0.2, a=0.6)
    out.markers.append(site_marker)
    line = marker(1, Marker.LINE_STRIP)
    line.scale.x = 0.05
    line.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0)
    if path is not None and len(path) >= 2:
        line.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in path]
    else:
        line.action = Marker.DELETE
    out.markers.append(line)
    spheres = marker(2, Marker.SPHERE_LIST)
    spheres.scale = Vector3(x=0.3, y=0.3, z=0.3)
    spheres.color = ColorRGBA(r=1.0, g=0.8, b=0.1, a=0.8)
    spheres.points = [Point(x=float(c[0]), y=float(c[1]), z=float(c[2])) for c in candidates]
    if not spheres.points:
        spheres.action = Marker.DELETE
    out.markers.append(spheres)
    text = marker(3, Marker.TEXT_VIEW_FACING)
    text.text = mode
    text.scale.z = 0.5
    text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    if site is not None:
        text.pose.position = Point(x=float(site[0]), y=float(site[1]), z=float(site[2]) + 2.0)
    out.markers.append(text)
    return out


def supervisor_markers(core, t: float):
    """The markers of a core/supervisor.Supervisor's state at sim time t [s]."""
    path = core.trajectory.positions(0.2) if core.trajectory is not None else None
    return aela_markers(t, site=core.chosen_site, path=path, mode=core.mode_text,
                        site_radius=core.config.landing_site.required_clearance,
                        candidates=[track.position for track in core.tracker.tracks])

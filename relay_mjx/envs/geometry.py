"""Geometry-aware contact: contact flag, normal and push points from poses and shapes alone.

No force sensor and no MuJoCo contact buffer is read: the robot is a disc of radius ``r`` and the
parcel a square of half side ``h`` at pose (x, y, yaw), and everything here is their analytic 2-D
geometry. All functions are pure jnp, batch over leading axes, and are gradient-safe (norms use a
double ``where`` so zero vectors give zero gradients, not NaN).
"""

from __future__ import annotations

import jax.numpy as jnp


def rot(yaw):
  """(..., 2, 2) rotation matrices."""
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)


def to_frame(x_axis, v):
  """World vectors ``v`` (..., 2) in the frame whose unit x-axis is ``x_axis`` (2,)."""
  c, s = x_axis[0], x_axis[1]
  return jnp.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], -1)


def from_frame(x_axis, v):
  """Frame vectors ``v`` (..., 2) back in world coordinates (the inverse of `to_frame`)."""
  c, s = x_axis[0], x_axis[1]
  return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def safe_norm(v, axis=-1, keepdims=False, eps=1e-12):
  n2 = jnp.sum(v * v, axis=axis, keepdims=keepdims)
  ok = n2 > eps
  return jnp.where(ok, jnp.sqrt(jnp.where(ok, n2, 1.0)), 0.0)


def safe_unit(v, eps=1e-12):
  n = safe_norm(v, keepdims=True, eps=eps)
  return jnp.where(n > 0, v / jnp.where(n > 0, n, 1.0), 0.0)


def to_box_frame(parcel_xy, yaw, q):
  """World point(s) ``q`` (..., 2) in the parcel frame."""
  d = q - parcel_xy
  return jnp.einsum("...ji,...j->...i", rot(yaw), d)  # R^T d


def box_signed_distance(parcel_xy, yaw, half, q):
  """Signed distance from ``q`` to the square's boundary (negative inside) and outward normal.

  Returns ``(dist (...,), normal (..., 2) world frame, closest (..., 2) world frame)``.
  """
  ql = to_box_frame(parcel_xy, yaw, q)
  clamped = jnp.clip(ql, -half, half)
  outside = ql - clamped
  d_out = safe_norm(outside)
  inside = jnp.all(jnp.abs(ql) <= half, -1)
  # inside: distance to the nearest face, normal along that face's axis
  depth = half - jnp.abs(ql)  # (..., 2)
  axis = jnp.argmin(depth, -1)
  n_in = jnp.where(axis[..., None] == jnp.arange(2), jnp.sign(ql) + (ql == 0), 0.0)
  n_local = jnp.where(inside[..., None], n_in, safe_unit(outside))
  dist = jnp.where(inside, -jnp.min(depth, -1), d_out)
  closest_local = jnp.where(inside[..., None], ql + n_local * jnp.min(depth, -1)[..., None],
                            clamped)
  r = rot(yaw)
  normal = jnp.einsum("...ij,...j->...i", r, n_local)
  closest = parcel_xy + jnp.einsum("...ij,...j->...i", r, closest_local)
  return dist, normal, closest


def ray_to_boundary(yaw, half, u):
  """Distance from the square's centre to its boundary along unit world direction(s) ``u``."""
  ul = jnp.einsum("...ji,...j->...i", rot(yaw), u)
  a = jnp.abs(ul)
  t = jnp.minimum(half / jnp.maximum(a[..., 0], 1e-6), half / jnp.maximum(a[..., 1], 1e-6))
  return jnp.minimum(t, jnp.sqrt(2.0) * half)


def push_point(parcel_xy, yaw, half, u, radius, gap=0.0, lateral=0.0):
  """Where a disc robot stands to push the parcel along unit direction ``u`` through its centre.

  The point lies on the line through the parcel centre, behind it (along ``-u``), with the disc
  ``gap`` metres off the boundary. Pushing there drives the parcel along ``u`` without torque.
  ``lateral`` (|lateral| < half) shifts that line sideways, to the left of ``u``; the disc stays
  ``gap`` off the boundary.
  """
  # Fix: this used to stand at ``ray_to_boundary + radius + gap`` along -u. Off a face normal the
  # disc then sits only ``(radius + gap) cos(angle)`` off the face, so for a yawed parcel it
  # overlapped the parcel (up to 1.4 cm at room lesson-1 starts). Now the distance along the ray
  # is the exit of the square dilated by ``radius + gap``, so the disc is exactly ``gap`` off.
  u = jnp.asarray(u)
  perp = jnp.stack([-u[..., 1], u[..., 0]], -1)
  lateral = jnp.asarray(lateral)[..., None]
  rho = jnp.asarray(radius + gap)
  r = rot(yaw)
  d = jnp.einsum("...ji,...j->...i", r, -u)  # ray direction in the parcel frame
  o = jnp.einsum("...ji,...j->...i", r, lateral * perp)  # ray origin (inside the square)
  # reflect into the first quadrant: the ray then leaves through the +x face, the +y face or
  # the rounded corner at (half, half)
  flip = jnp.where(d < 0, -1.0, 1.0)
  a, o = d * flip, o * flip
  hr = half + rho
  sx = (hr - o[..., 0]) / jnp.maximum(a[..., 0], 1e-9)
  sy = (hr - o[..., 1]) / jnp.maximum(a[..., 1], 1e-9)
  x_first = sx <= sy
  s_face = jnp.where(x_first, sx, sy)
  on_face = jnp.where(x_first, o[..., 1] + sx * a[..., 1], o[..., 0] + sy * a[..., 0]) <= half
  c = half - o  # corner relative to the origin; solve |s a - c| = rho for the far root
  b = jnp.sum(a * c, -1)
  disc = b * b - jnp.sum(c * c, -1) + rho * rho
  ok = disc > 0
  s_corner = b + jnp.where(ok, jnp.sqrt(jnp.where(ok, disc, 1.0)), 0.0)
  s = jnp.where(on_face, s_face, s_corner)
  return parcel_xy + lateral * perp - u * s[..., None]


def candidate_push_points(parcel_xy, yaw, half, radius, num, gap=0.0):
  """(..., num, 2) push positions on rays at ``yaw + 2 pi k / num`` around the parcel."""
  ang = yaw[..., None] + 2.0 * jnp.pi * jnp.arange(num) / num
  out = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)  # (..., num, 2) outward ray directions
  t = ray_to_boundary(yaw[..., None], half, out)
  return parcel_xy[..., None, :] + out * (t + radius + gap)[..., None]


def robot_parcel_contact(robot_xy, radius, parcel_xy, yaw, half, tol=0.01):
  """Contact between a disc robot and the parcel from their geometry.

  Returns ``(in_contact (...,) bool, gap (...,) metres (negative: overlap), normal (..., 2))``
  where ``normal`` points from the parcel towards the robot.
  """
  d, n, _ = box_signed_distance(parcel_xy, yaw, half, robot_xy)
  gap = d - radius
  return gap <= tol, gap, n

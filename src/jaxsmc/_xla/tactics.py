"""Speed tactics for XLA (CPU first), kept apart from the physics and the control laws.

Each helper changes no value; each is tested equal to the plain expression it replaces
(``tests/test_xla.py``), and what it bought is measured in ``docs/performance.md``:

* :func:`sincos`: sine and cosine in plain arithmetic XLA vectorises, computed once per argument;
* :func:`cotangent_once`: the identity, whose cotangent XLA sums once instead of in every reader;
* :func:`keep`: the divergence freeze ``where(valid, new, old)`` under ``jax.checkpoint``;
* :func:`vary_like`: the ``shard_map`` varying-axes cast a scan carry needs;
* :func:`sum_to`: a cotangent summed back to its primal's shape (for the hand-written backward
  passes of :mod:`jaxsmc._xla.quadrotor_vjp` and :mod:`jaxsmc._xla.desaturation_vjp`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def unfoldable_one(x):
    """Ones shaped like ``x`` that XLA cannot fold (2 where ``x`` is NaN, which a division by it
    keeps NaN). Dividing by it changes no value. XLA fuses a cheap operation into every fusion that
    reads it, recomputing it in each; a division is an expensive operation, which XLA does not
    duplicate, so the quotient is computed once and stored. ``jax.lax.optimization_barrier``
    cannot do this on XLA:CPU, whose pipeline expands barriers before fusion."""
    return jnp.where(jnp.isnan(x), 2.0, 1.0).astype(x.dtype)


# --- sine and cosine for the plant's hot path ------------------------------------------------
# XLA:CPU lowers jnp.sin to a slow element loop (about 4 ns an element here, against 0.2 ns for a
# multiply-add), and the RK4 plant needs twelve sines and cosines a step. ``sincos`` computes both
# with one Cody–Waite range reduction by π/2 and the fdlibm (float64) or Cephes (float32) minimax
# kernels on [-π/4, π/4], in plain arithmetic XLA vectorises. Accuracy: within 2 ulp of libm for
# |x| < 2^19 (checked in tests); beyond that the reduction loses digits but stays finite.
#
# Both results are divided by :func:`unfoldable_one`: without it XLA fused a copy of the
# polynomial into each fusion that reads a sine or cosine (in the plant's acceleration fusion once
# per row, in the gradient's segment re-run once per stored product: 14 copies a stage); what
# that cost is measured in docs/performance.md.

_F64 = dict(
    p1=1.57079632673412561417e00,
    p2=6.07710050630396597660e-11,
    p3=2.02226624871116645580e-21,
    s=(
        -1.66666666666666324348e-01,
        8.33333333332248946124e-03,
        -1.98412698298579493134e-04,
        2.75573137070700676789e-06,
        -2.50507602534068634195e-08,
        1.58969099521155010221e-10,
    ),
    c=(
        4.16666666666666019037e-02,
        -1.38888888888741095749e-03,
        2.48015872894767294178e-05,
        -2.75573143513906633035e-07,
        2.08757232129817482790e-09,
        -1.13596475577881948265e-11,
    ),
)
_F32 = dict(
    p1=1.5703125,
    p2=4.837512969970703125e-4,
    p3=7.54978995489188216e-8,
    s=(-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4),
    c=(4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5),
)


def _horner(z, coeffs):
    acc = coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = c + z * acc
    return acc


@jax.custom_jvp
def sincos(x):
    r""":math:`(\sin x, \cos x)` for float32 or float64 ``x``, vectorisable by XLA. Its derivative
    is the exact :math:`(\cos x, -\sin x)`, from the same values (not the polynomial's)."""
    x = jnp.asarray(x)
    k = _F64 if x.dtype == jnp.float64 else _F32
    n = jnp.floor(x * (2.0 / jnp.pi) + 0.5)
    r = ((x - n * k["p1"]) - n * k["p2"]) - n * k["p3"]
    z = r * r
    s = r + r * z * _horner(z, k["s"])
    c = 1.0 - 0.5 * z + z * z * _horner(z, k["c"])
    q = n.astype(jnp.int32)
    odd = (q & 1) == 1
    s, c = jnp.where(odd, c, s), jnp.where(odd, s, c)
    one = unfoldable_one(x)
    return jnp.where((q & 2) == 2, -s, s) / one, jnp.where(((q + 1) & 2) == 2, -c, c) / one


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


@jax.custom_jvp
def cotangent_once(x):
    r"""The identity, whose derivative divides by :func:`unfoldable_one` of ``x``: its transpose
    in the backward pass is a division of the cotangent, so XLA sums the cotangent of a value with
    many readers once, instead of re-summing it inside every backward fusion that needs it. Values
    and derivatives are unchanged (where ``x`` is NaN the tangent is halved; it is NaN's anyway)."""
    return x


@cotangent_once.defjvp
def _cotangent_once_jvp(primals, tangents):
    (x,), (t,) = primals, tangents
    return x, t / unfoldable_one(x)


def _varying_axes(a) -> frozenset:
    """Mesh axes along which ``a`` varies inside ``shard_map`` (empty outside it)."""
    t = jax.typeof(a)
    mat = getattr(t, "manual_axis_type", None)
    return frozenset(mat.varying) if mat is not None else frozenset(getattr(t, "vma", ()))


def sum_to(ct, like):
    """``ct`` summed over the axes along which ``like`` was broadcast: leading axes it lacks, and
    its size-1 axes."""
    ct = jnp.sum(ct, axis=tuple(range(ct.ndim - like.ndim))) if ct.ndim > like.ndim else ct
    axes = tuple(i for i, (n, k) in enumerate(zip(like.shape, ct.shape)) if n == 1 and k != 1)
    return jnp.sum(ct, axis=axes, keepdims=True) if axes else ct


def vary_like(tree, ref):
    """Cast the leaves of ``tree`` to vary along every ``shard_map`` axis that some leaf of ``ref``
    varies along (a scan carry must have one type in and out; constants such as zero accumulators,
    and anything derived only from replicated parameters, start invariant)."""
    axes = frozenset().union(*(_varying_axes(a) for a in jax.tree.leaves(ref)))

    def cast(a):
        missing = tuple(sorted(axes - _varying_axes(a)))
        return jax.lax.pcast(a, missing, to="varying") if missing else a

    return jax.tree.map(cast, tree) if axes else tree


@jax.checkpoint
def keep(valid, new, old):
    """Leaf by leaf, ``new`` where ``valid`` (shape ``batch``), else ``old``: the divergence freeze.

    Under ``jax.checkpoint``, so that a reverse pass keeps the mask itself: JAX's derivative of
    ``where`` keeps the mask broadcast to each leaf's shape, which a gradient's segment re-run
    stored once per leaf of the state and the controller memory, every step (docs/performance.md)."""
    return jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, old)

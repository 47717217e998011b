"""
Generate a straight-line Python kernel of the VDC recursion for one model (speed only).

The generated function computes exactly what `VdcController._kernel` computes (vdc_math.md
sections 3-4 and the s of section 5), but with every constant (joint placements, axes, Jw, gains)
written as a literal and every product with a structural 0 or +-1 folded away (entries within
1e-13 of 0/+-1 are snapped). With axis-aligned joints and simple placements this removes most of
the arithmetic of the generic loop. The tests run both kernels against Pinocchio.
"""

import math
from typing import Callable, List, Sequence, Tuple, Union

Value = Union[float, str]
SNAP = 1e-13


def _snap(x: float) -> float:
    for ref in (0.0, 1.0, -1.0):
        if abs(x - ref) < SNAP:
            return ref
    return float(x)


def _sum(terms: Sequence[Tuple[float, Sequence[Value]]]) -> Value:
    """Return sum_i coef_i * prod(factors_i), folding constants; a float if constant."""
    const = 0.0
    parts: List[str] = []
    for coef, factors in terms:
        c = float(coef)
        names = []
        for f in factors:
            if isinstance(f, str):
                names.append(f if f.isidentifier() else f'({f})')
            else:
                c *= f
        if c == 0.0:
            continue
        if not names:
            const += c
            continue
        body = ' * '.join(names)
        if c == 1.0:
            parts.append(f'+ {body}')
        elif c == -1.0:
            parts.append(f'- {body}')
        elif c < 0:
            parts.append(f'- {-c!r} * {body}')
        else:
            parts.append(f'+ {c!r} * {body}')
    if not parts:
        return const
    text = ' '.join(parts)
    text = text[2:] if text.startswith('+ ') else '-' + text[2:]
    if const != 0.0:
        text = f'{const!r} + {text}'
    return text


class _Gen:
    """Accumulates source lines; `let` binds non-trivial expressions to locals."""

    def __init__(self) -> None:
        self.lines: List[str] = []

    def let(self, name: str, value: Value) -> Value:
        if isinstance(value, float) or value.isidentifier():
            return value
        self.lines.append(f'    {name} = {value}')
        return name

    def vec(self, prefix: str, values: Sequence[Value]) -> List[Value]:
        return [self.let(f'{prefix}{i}', v) for i, v in enumerate(values)]


def _cross(a: Sequence[Value], b: Sequence[Value]) -> List[Value]:
    return [_sum([(1, (a[1], b[2])), (-1, (a[2], b[1]))]),
            _sum([(1, (a[2], b[0])), (-1, (a[0], b[2]))]),
            _sum([(1, (a[0], b[1])), (-1, (a[1], b[0]))])]


def _add(a: Sequence[Value], b: Sequence[Value]) -> List[Value]:
    return [_sum([(1, (x,)), (1, (y,))]) for x, y in zip(a, b)]


def _rot_t(r: Sequence[Value], x: Sequence[Value]) -> List[Value]:
    """R^T x for R given row-major as 9 values."""
    return [_sum([(1, (r[i * 3 + k], x[i])) for i in range(3)]) for k in range(3)]


def _rot(r: Sequence[Value], x: Sequence[Value]) -> List[Value]:
    """R x for R given row-major as 9 values."""
    return [_sum([(1, (r[k * 3 + i], x[i])) for i in range(3)]) for k in range(3)]


def _wrench(g: _Gen, p: str, o: int, vr, wr, a, al, grav, e, u, want_s: bool):
    """Emit Y theta (6 values) and, if want_s, the 13 s values (names) for one body."""
    th = [f'{p}t{i}' for i in range(13)]
    g.lines.append(f'    ({", ".join(th)},) = th[{o}:{o + 13}]')
    m, hx, hy, hz, t5, t6, t7, t8, t9, t10, t11, t12, t13 = th
    w = g.vec(p + 'w', [_sum([(1, (x,)), (-1, (y,))]) for x, y in zip(wr, u)])
    pv = g.vec(p + 'pp', _add(_add(a, _cross(w, vr)), grav))
    wx, wy, wz = w
    rx, ry, rz = wr
    prods = {}
    for i, wi in enumerate(w):
        for j, rj in enumerate(wr):
            prods[i, j] = g.let(f'{p}o{i}{j}', _sum([(1, (wi, rj))]))
    xx, xy, xz = prods[0, 0], prods[0, 1], prods[0, 2]
    yx, yy, yz = prods[1, 0], prods[1, 1], prods[1, 2]
    zx, zy, zz = prods[2, 0], prods[2, 1], prods[2, 2]
    lx, ly, lz = al
    b = g.vec(p + 'b', [_sum([(1, (lx,)), (1, (yz,)), (-1, (zy,))]),
                        _sum([(1, (ly,)), (1, (zx,)), (-1, (xz,))]),
                        _sum([(1, (lz,)), (1, (xy,)), (-1, (yx,))])])
    h = (hx, hy, hz)
    qv = g.vec(p + 'q', _cross(wr, h))
    ah = _cross(al, h)
    wq = _cross(w, qv)
    f = [g.let(f'{p}f{i}', _sum([(1, (m, pv[i])), (1, (ah[i],)), (1, (wq[i],))]))
         for i in range(3)]
    p1 = g.let(p + 'p1', _sum([(1, (ly,)), (-1, (xz,))]))
    p2 = g.let(p + 'p2', _sum([(1, (lz,)), (1, (xy,))]))
    p3 = g.let(p + 'p3', _sum([(1, (lx,)), (1, (yz,))]))
    p4 = g.let(p + 'p4', _sum([(1, (lz,)), (-1, (yx,))]))
    p5 = g.let(p + 'p5', _sum([(1, (lx,)), (-1, (zy,))]))
    p6 = g.let(p + 'p6', _sum([(1, (ly,)), (1, (zx,))]))
    d1 = g.let(p + 'd1', _sum([(1, (zz,)), (-1, (yy,))]))
    d2 = g.let(p + 'd2', _sum([(1, (xx,)), (-1, (zz,))]))
    d3 = g.let(p + 'd3', _sum([(1, (yy,)), (-1, (xx,))]))
    hp = _cross(h, pv)
    bx, by, bz = b
    n0 = _sum([(1, (hp[0],)), (1, (t6, p3)), (1, (t7, p5)), (-1, (t8, p1)), (-1, (t9, p2)),
               (1, (t10, d1)), (1, (t11, bx)), (-1, (t12, zy)), (1, (t13, yz))])
    n1 = _sum([(1, (hp[1],)), (1, (t5, p1)), (1, (t7, p6)), (-1, (t8, p3)), (1, (t9, d2)),
               (-1, (t10, p4)), (1, (t11, zx)), (1, (t12, by)), (-1, (t13, xz))])
    n2 = _sum([(1, (hp[2],)), (1, (t5, p2)), (1, (t6, p4)), (1, (t8, d3)), (-1, (t9, p5)),
               (-1, (t10, p6)), (-1, (t11, yx)), (1, (t12, xy)), (1, (t13, bz))])
    n = [g.let(p + 'n0', n0), g.let(p + 'n1', n1), g.let(p + 'n2', n2)]
    s_names: List[Value] = []
    if want_s:
        ex, ey, ez = e
        ux, uy, uz = u
        px, py, pz = pv
        re = g.let(p + 're', _sum([(1, (rx, ex)), (1, (ry, ey)), (1, (rz, ez))]))
        wr_ = g.let(p + 'wr', _sum([(1, (xx,)), (1, (yy,)), (1, (zz,))]))
        exprs = [
            _sum([(1, (px, ex)), (1, (py, ey)), (1, (pz, ez))]),
            _sum([(1, (ey, lz)), (-1, (ez, ly)), (1, (wx, re)), (-1, (wr_, ex)), (1, (py, uz)),
                  (-1, (pz, uy))]),
            _sum([(1, (ez, lx)), (-1, (ex, lz)), (1, (wy, re)), (-1, (wr_, ey)), (1, (pz, ux)),
                  (-1, (px, uz))]),
            _sum([(1, (ex, ly)), (-1, (ey, lx)), (1, (wz, re)), (-1, (wr_, ez)), (1, (px, uy)),
                  (-1, (py, ux))]),
            _sum([(1, (p1, uy)), (1, (p2, uz))]),
            _sum([(1, (p3, ux)), (1, (p4, uz))]),
            _sum([(1, (p5, ux)), (1, (p6, uy))]),
            _sum([(-1, (p1, ux)), (-1, (p3, uy)), (1, (d3, uz))]),
            _sum([(-1, (p2, ux)), (1, (d2, uy)), (-1, (p5, uz))]),
            _sum([(1, (d1, ux)), (-1, (p4, uy)), (-1, (p6, uz))]),
            _sum([(1, (bx, ux)), (1, (zx, uy)), (-1, (yx, uz))]),
            _sum([(-1, (zy, ux)), (1, (by, uy)), (1, (xy, uz))]),
            _sum([(1, (yz, ux)), (-1, (xz, uy)), (1, (bz, uz))])]
        s_names = [g.let(f'{p}s{i}', x) for i, x in enumerate(exprs)]
    return f + n, s_names


def generate(ctrl, want_s: bool) -> Tuple[str, Callable]:
    """Return (source, function) of the kernel for a constructed VdcController."""
    g = _Gen()
    n = ctrl.n
    g.lines.append('def kernel(q, qd, qdr, qddr, th, gx, gy, gz, sin, cos, tanh):')
    for name in ('q', 'qd', 'qdr', 'qddr'):
        g.lines.append(f'    ({", ".join(f"{name}_{k}" for k in range(n))},) = {name}')
    grav = ['gx', 'gy', 'gz']
    s_all: List[Value] = []
    mobile = ctrl._jw is not None
    if mobile:
        jw = [_snap(x) for x in ctrl._jw]                    # row-major 6 x 2

        def jmul(a: str, b: str) -> List[Value]:
            return [_sum([(jw[2 * i], (a,)), (jw[2 * i + 1], (b,))]) for i in range(6)]
        g.lines.append('    d_0 = qdr_0 - qd_0')
        g.lines.append('    d_1 = qdr_1 - qd_1')
        vr = g.vec('P_vr', jmul('qdr_0', 'qdr_1'))
        dv = g.vec('P_dv', jmul('d_0', 'd_1'))
        ar = g.vec('P_ar', jmul('qddr_0', 'qddr_1'))
        root = (vr[:3], vr[3:], dv[:3], dv[3:], ar[:3], ar[3:], grav)
        fp, sp = _wrench(g, 'P_', 0, vr[:3], vr[3:], ar[:3], ar[3:], grav, dv[:3], dv[3:],
                         want_s)
        s_all += sp
        kp = [_snap(x) for x in ctrl._kp]
        facc = [g.let(f'P_F{i}', _sum([(1, (fp[i],)), (kp[i], (dv[i],))])) for i in range(6)]
    else:
        zero = [0.0, 0.0, 0.0]
        root = (zero, zero, zero, zero, zero, zero, grav)
        facc = [0.0] * 6
    states = {}
    geo = {}
    acc = {}
    for k in range(n):
        (kind, parent, am, bm, cm, extra, axis, kb, _, o, _) = ctrl._bodies[k]
        p = f'b{k}_'
        vr, wr, e, u, a, al, pg = root if parent < 0 else states[parent]
        axis = [_snap(x) for x in axis]
        if kind == 0:
            g.lines.append(f'    {p}s = sin(q_{k})')
            g.lines.append(f'    {p}c = cos(q_{k})')
            # R = A + sin B + (1 - cos) C = (A + C) + sin B - cos C
            rmat = [g.let(f'{p}R{i}', _sum([(_snap(am[i] + cm[i]), ()),
                                            (_snap(bm[i]), (f'{p}s',)),
                                            (-_snap(cm[i]), (f'{p}c',))]))
                    for i in range(9)]
            t = [_snap(x) for x in extra]
        else:
            rmat = [_snap(x) for x in am]
            px0, py0, pz0, dx, dy, dz = (_snap(x) for x in extra)
            t = g.vec(p + 'tr', [_sum([(px0, ()), (dx, (f'q_{k}',))]),
                                 _sum([(py0, ()), (dy, (f'q_{k}',))]),
                                 _sum([(pz0, ()), (dz, (f'q_{k}',))])])
        x1 = g.vec(p + 'sv', _add(vr, _cross(wr, t)))
        x2 = g.vec(p + 'se', _add(e, _cross(u, t)))
        x3 = g.vec(p + 'sa', _add(a, _cross(al, t)))
        cv = g.vec(p + 'v', _rot_t(rmat, x1))
        cr = _rot_t(rmat, wr)
        ce = _rot_t(rmat, x2)
        cu = _rot_t(rmat, u)
        ca = _rot_t(rmat, x3)
        cl = _rot_t(rmat, al)
        cg = g.vec(p + 'g', _rot_t(rmat, pg))
        w = g.vec(p + 'jw', [_sum([(ax, (f'qd_{k}',))]) for ax in axis])
        qr = f'qdr_{k}'
        qa = f'qddr_{k}'
        g.lines.append(f'    {p}dq = qdr_{k} - qd_{k}')
        dq = f'{p}dq'
        if kind == 0:
            cr = g.vec(p + 'xr', cr)                  # U^T V_r angular, before z qd_r
            ca = _add(ca, _cross(cv, w))
            cl = _add(_add(cl, _cross(cr, w)), [_sum([(ax, (qa,))]) for ax in axis])
            cr = _add(cr, [_sum([(ax, (qr,))]) for ax in axis])
            cu = _add(cu, [_sum([(ax, (dq,))]) for ax in axis])
        else:
            cr = g.vec(p + 'xr', cr)
            ca = _add(_add(ca, _cross(cr, w)), [_sum([(ax, (qa,))]) for ax in axis])
            cv = g.vec(p + 'v2', _add(cv, [_sum([(ax, (qr,))]) for ax in axis]))
            ce = _add(ce, [_sum([(ax, (dq,))]) for ax in axis])
        cr = g.vec(p + 'r', cr)
        ce = g.vec(p + 'e', ce)
        cu = g.vec(p + 'u', cu)
        ca = g.vec(p + 'a', ca)
        cl = g.vec(p + 'l', cl)
        states[k] = (cv, cr, ce, cu, ca, cl, cg)
        geo[k] = (rmat, t)
        fw, sw = _wrench(g, p, o, cv, cr, ca, cl, cg, ce, cu, want_s)
        s_all += sw
        kb = [_snap(x) for x in kb]
        dv6 = list(ce) + list(cu)
        acc[k] = [_sum([(1, (fw[i],)), (kb[i], (dv6[i],))]) for i in range(6)]
    # backward recursion
    tau: List[Value] = [0.0] * n
    s_act: List[List[Value]] = [[] for _ in range(n)]
    eps = float(ctrl._eps)
    for k in range(n - 1, -1, -1):
        (kind, parent, _, _, _, _, axis, _, ka, _, oa) = ctrl._bodies[k]
        p = f'b{k}_'
        axis = [_snap(x) for x in axis]
        fvec = [g.let(f'{p}F{i}', acc[k][i]) for i in range(6)]
        comp = fvec[3:] if kind == 0 else fvec[:3]
        tj = _sum([(ax, (c,)) for ax, c in zip(axis, comp)])
        g.lines.append(f'    ({p}xJ, {p}xV, {p}xC, {p}xO) = th[{oa}:{oa + 4}]')
        g.lines.append(f'    {p}sg = tanh(qdr_{k} * {1.0 / eps!r})')
        dq = f'{p}dq'
        tau[k] = g.let(f'tau_{k}', _sum([(1, (tj,)), (1, (f'{p}xJ', f'qddr_{k}')),
                                         (1, (f'{p}xV', f'qdr_{k}')), (1, (f'{p}xC', f'{p}sg')),
                                         (1, (f'{p}xO',)), (float(ka), (dq,))]))
        if want_s:
            s_act[k] = [_sum([(1, (f'qddr_{k}', dq))]), _sum([(1, (f'qdr_{k}', dq))]),
                        _sum([(1, (f'{p}sg', dq))]), dq]
        rmat, t = geo[k]
        fp_ = g.vec(p + 'Fp', _rot(rmat, fvec[:3]))
        mp_ = _add(_rot(rmat, fvec[3:]), _cross(t, fp_))
        target = facc if parent < 0 else acc[parent]
        for i in range(3):
            target[i] = _sum([(1, (target[i],)), (1, (fp_[i],))])
            target[3 + i] = _sum([(1, (target[3 + i],)), (1, (mp_[i],))])
        if parent >= 0:
            acc[parent] = [g.let(f'b{parent}_A{i}_{k}', x) for i, x in enumerate(target)]
        if parent < 0 and mobile:
            facc[:] = [g.let(f'P_F{i}_{k}', x) for i, x in enumerate(facc)]
    if mobile:
        jw = [_snap(x) for x in ctrl._jw]
        for i in range(2):
            tau[i] = _sum([(1, (tau[i],))] + [(jw[2 * r + i], (facc[r],)) for r in range(6)])
    for act in s_act:
        s_all += act
    tau_txt = ', '.join(repr(x) if isinstance(x, float) else x for x in tau)
    if want_s:
        s_txt = ', '.join(repr(x) if isinstance(x, float) else x for x in s_all)
        g.lines.append(f'    return [{tau_txt}], [{s_txt}]')
    else:
        g.lines.append(f'    return [{tau_txt}], None')
    src = '\n'.join(g.lines) + '\n'
    scope: dict = {}
    exec(compile(src, f'<vdc kernel {id(ctrl)}>', 'exec'), scope)  # noqa: S102
    return src, scope['kernel']


def bind(fn: Callable, ctrl) -> Callable:
    """Return kernel(q, qd, qdr, qddr, th, grav) calling the generated fn with the math funcs."""
    sin, cos, tanh = math.sin, math.cos, math.tanh

    def kernel(q, qd, qdr, qddr, th, grav):
        return fn(q, qd, qdr, qddr, th, grav[0], grav[1], grav[2], sin, cos, tanh)
    return kernel

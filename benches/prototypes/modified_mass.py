"""A prototype, not part of flexcrank: does a modified ("algorithmic") mass
remove the period error that bounds flexcrank's speed at equal accuracy?

At the steps that meet 0.5 % rms, both flexcrank's and Exudyn's error in
mid_defl is the first elastic mode's (~245 Hz loaded): the trapezoidal
rule's period elongation (omega h)^2 / 12 (examples/work_precision.rs
prints each error's spectrum). Dahlquist's barrier rules out an A-stable
multistep rule of higher order with one solve per step; this prototype
tries the other way, one solve per step with the inertia term changed:

  M' = M - (h^2/6) K + b4 h^4 K D^-1 K,   D = diag(M),

whose -(h^2/6) K cancels the elongation of the resolved modes, and whose
h^4 term keeps M' positive definite for every step (b4 at least
lambda_max(D, M) / 144), so unresolved modes stay unconditionally stable
(scheme B; C is a dense modal filter for comparison, A plain Newmark).

The model: a pinned-pinned Euler-Bernoulli beam of 8 Hermite elements
with the rod's 245-Hz first mode, 0.5 % modal damping, a load of 10 and
20 Hz sines plus a smoothed step (the first mode's ringing), over 2 s.
The reference is a Richardson combination of Newmark at 1e-6 and 2e-6 s.
Prints each scheme's rms and max error of the midspan deflection at the
1-ms samples, the undamped energy ratio (stability), and the largest
step meeting 0.5 % and 0.1 % rms. Run with the peers' venv (numpy), in
about 20 minutes on one core:

    OMP_NUM_THREADS=1 target/peers-venv/bin/python benches/prototypes/modified_mass.py

Measured 2026-12-21 (docs/performance-log.md): B's error about 65 times
A's smaller at equal step, still second order; at 0.5 % rms a step about
4 times larger (interpolated; 6.7 on the grid of steps), 6 times at 0.1 %.
"""
import sys, time
import numpy as np

L, E, rho, b = 0.3048, 7.1e10, 2710.0, 0.0254
f1_target = 245.0
# f1 = (pi/2/L^2) sqrt(EI/rhoA), EI/rhoA = E h^2/(12 rho)
hgt = f1_target * 2 * L**2 / np.pi / np.sqrt(E / (12 * rho))
A_ = b * hgt; I_ = b * hgt**3 / 12; EI = E * I_; rA = rho * A_
ne = 8; le = L / ne; nn = ne + 1; ndof = 2 * nn

ke = EI / le**3 * np.array([[12, 6*le, -12, 6*le], [6*le, 4*le**2, -6*le, 2*le**2],
                            [-12, -6*le, 12, -6*le], [6*le, 2*le**2, -6*le, 4*le**2]])
me = rA * le / 420 * np.array([[156, 22*le, 54, -13*le], [22*le, 4*le**2, 13*le, -3*le**2],
                               [54, 13*le, 156, -22*le], [-13*le, -3*le**2, -22*le, 4*le**2]])
Kf = np.zeros((ndof, ndof)); Mf = np.zeros((ndof, ndof)); Ff = np.zeros(ndof)
gx, gw = np.polynomial.legendre.leggauss(8)
for e in range(ne):
    idx = np.arange(2*e, 2*e+4)
    Kf[np.ix_(idx, idx)] += ke; Mf[np.ix_(idx, idx)] += me
    for xi, w in zip(gx, gw):
        s = (xi + 1) / 2
        N = np.array([1 - 3*s**2 + 2*s**3, le*(s - 2*s**2 + s**3), 3*s**2 - 2*s**3, le*(-s**2 + s**3)])
        Ff[idx] += w * le / 2 * N * np.sin(np.pi * (e*le + s*le) / L)
free = [i for i in range(ndof) if i not in (0, 2*(nn-1))]
K = Kf[np.ix_(free, free)]; M = Mf[np.ix_(free, free)]; F1 = Ff[free]
n = K.shape[0]
mid = free.index(2*(nn//2))

def geig(A, B):
    Lc = np.linalg.cholesky(B); Li = np.linalg.inv(Lc)
    return np.linalg.eigvalsh(Li @ A @ Li.T)
lam = geig(K, M); om = np.sqrt(lam)
om1 = om[0]; zeta = 0.005; beta_d = 2*zeta/om1
C = beta_d * K
# q0: static midspan amplitude for unit q0 is L^4/(pi^4 EI); make peak ~1e-4
q0 = 1e-4 / 2.3 * np.pi**4 * EI / L**4
F = q0 * F1

def g(t):
    t = np.asarray(t, float)
    out = np.sin(2*np.pi*10*t) + 0.5*np.sin(2*np.pi*20*t + 0.3)
    r = np.clip((t - 0.05) / 0.002, 0, 1)
    out = out + 0.8 * (1 - np.cos(np.pi * r)) / 2
    return out

T_END = 2.0; DT_OUT = 1e-3

def newmark_map(Mp, C, K, h, bN=0.25, gN=0.5):
    """z=[u,v,a]; z_{n+1} = T z_n + r g_{n+1}"""
    n = K.shape[0]
    Keff = K + gN/(bN*h)*C + Mp/(bN*h*h)
    Ki = np.linalg.inv(Keff)
    Au = Ki @ (Mp/(bN*h*h) + gN/(bN*h)*C)
    Av = Ki @ (Mp/(bN*h) + (gN/bN - 1)*C)
    Aa = Ki @ (Mp*(1/(2*bN) - 1) + h*(gN/(2*bN) - 1)*C)
    I = np.eye(n)
    # u1 = Au u + Av v + Aa a + Ki f
    # a1 = (u1-u)/(b h^2) - v/(b h) - (1/(2b)-1) a
    # v1 = v + h((1-g) a + g a1)
    Tu = np.hstack([Au, Av, Aa])
    Ta = (Tu - np.hstack([I, 0*I, 0*I])) / (bN*h*h) - np.hstack([0*I, I/(bN*h), (1/(2*bN)-1)*I])
    Tv = np.hstack([0*I, I, h*(1-gN)*I]) + h*gN*Ta
    T = np.vstack([Tu, Tv, Ta])
    ru = Ki @ F
    ra = ru / (bN*h*h)
    rv = h*gN*ra
    r = np.concatenate([ru, rv, ra])
    return T, r

def run_forced(Mp, h):
    nsteps = int(round(T_END / h)); k = int(round(DT_OUT / h))
    assert abs(k*h - DT_OUT) < 1e-12 * DT_OUT * 1e3
    T, r = newmark_map(Mp, C, K, h)
    gs = g(np.arange(nsteps + 1) * h)
    z = np.zeros(3*n)  # rest; g(0)=0.5 sin(0.3) != 0 -> consistent a0 = Mp^-1 f(0)
    z[2*n:] = np.linalg.solve(Mp, F * gs[0])
    out = np.empty(nsteps // k + 1); out[0] = 0.0; j = 1
    Tm = T; rr = r
    for i in range(1, nsteps + 1):
        z = Tm @ z + rr * gs[i]
        if i % k == 0:
            out[j] = z[mid]; j += 1
    return out

def run_free(Mp, h, seed=1):
    rng = np.random.default_rng(seed)
    nsteps = int(round(T_END / h))
    T, _ = newmark_map(Mp, 0*K, K, h)
    u0 = rng.standard_normal(n) * 1e-4
    a0 = np.linalg.solve(Mp, -K @ u0)
    z = np.concatenate([u0, np.zeros(n), a0])
    def en(z):
        u, v = z[:n], z[n:2*n]
        return 0.5 * v @ Mp @ v + 0.5 * u @ K @ u
    E0 = en(z); emax = 1.0
    Zs = np.empty((nsteps, 3*n))
    for i in range(nsteps):
        z = T @ z; Zs[i] = z
    U = Zs[:, :n]; V = Zs[:, n:2*n]
    Es = 0.5*np.einsum('ij,jk,ik->i', V, Mp, V) + 0.5*np.einsum('ij,jk,ik->i', U, K, U)
    return max(Es.max() / E0, 1.0), Es[-1] / E0

D = np.diag(np.diag(M)); Dinv = np.diag(1/np.diag(M))
G = K @ Dinv @ K
def Mp_B(h, b4): return M - h*h/6*K + b4*h**4*G
def Mp_C(h, a=0.25): return M - h*h/6*K @ np.linalg.solve(M + a*h*h*K, M)

def b4min(h):
    P = M - h*h/6*K
    lmx = geig(-P, h**4 * G).max()
    return max(lmx, 0.0)

hs = [1e-5, 2e-5, 2.5e-5, 5e-5, 1e-4, 1.25e-4, 2e-4, 2.5e-4, 1/3000, 5e-4, 1e-3]

if __name__ == '__main__':
    res = {}
    print(f"height={hgt*1e3:.4f} mm, FE f1={om1/2/np.pi:.3f} Hz (analytic {f1_target}), fmax={om[-1]/2/np.pi:.4g} Hz, beta={beta_d:.4e}, q0={q0:.4g} N/m")
    print("FE freqs Hz:", np.round(om/2/np.pi, 1))
    # b4 analysis
    b4_list = [b4min(h) for h in hs]
    hscan = np.logspace(-8, -1, 1401)
    b4_scan = np.array([b4min(h) for h in hscan])
    i_pk = b4_scan.argmax()
    CS = geig(D, M).max() / 144
    b4 = 1.5 * max(b4_list)
    print(f"b4min over tried h: max={max(b4_list):.5g} at h={hs[int(np.argmax(b4_list))]:.3g}; b4 used = {b4:.5g}")
    print(f"b4min scan over h in [1e-8,1e-1]: sup={b4_scan.max():.5g} at h={hscan[i_pk]:.3g} (omega_max*h={om[-1]*hscan[i_pk]:.3f}); C-S bound lam_max(D,M)/144={CS:.5g}")
    bad = hscan[np.array([geig(Mp_B(h, b4), M).min() <= 0 for h in hscan])]
    print(f"with b4={b4:.4g}: M' indefinite for h in scan: {('none' if bad.size==0 else f'{bad.min():.3g}..{bad.max():.3g} ({bad.size} pts)')}")
    lmM = np.linalg.eigvalsh(M).min()
    print("h, b4min(h), lam_min(M'_B)/lam_min(M), lam_min(M'_B,M) [gen.], lam_min(M'_C,M)")
    for h, bm in zip(hs, b4_list):
        MB = Mp_B(h, b4)
        print(f"  {h:.4e}  {bm:.4g}  {np.linalg.eigvalsh(MB).min()/lmM:.4g}  {geig(MB, M).min():.4g}  {geig(Mp_C(h), M).min():.4g}")
    sys.stdout.flush()
    # reference
    t0 = time.time()
    r1 = run_forced(M, 1e-6); r2 = run_forced(M, 2e-6)
    ref = (4*r1 - r2)/3
    pk = np.abs(ref).max()
    print(f"ref: peak |w_mid|={pk:.4e} m; rms(h1e-6 - h2e-6)/peak={np.sqrt(np.mean((r1-r2)**2))/pk:.3e}; "
          f"rms(h1e-6 - Richardson)/peak={np.sqrt(np.mean((r1-ref)**2))/pk:.3e}  ({time.time()-t0:.0f}s)")
    sys.stdout.flush()
    tt = np.arange(len(ref)) * DT_OUT
    meth = {'A': lambda h: M, 'B': lambda h: Mp_B(h, b4), 'C': lambda h: Mp_C(h)}
    table = {}
    for h in hs:
        for name, mf in meth.items():
            Mp = mf(h)
            w = run_forced(Mp, h)
            err = w - ref
            rms = np.sqrt(np.mean(err**2))/pk*100; mx = np.abs(err).max()/pk*100
            emax, eend = run_free(Mp, h)
            # modal period error of mode 1 (theory): trapezoid on m' w'' + k w = 0
            table[(name, h)] = (rms, mx, emax, eend)
            if name == 'A' and abs(h - 1e-4) < 1e-12:
                ef = np.fft.rfft(err); fr = np.fft.rfftfreq(len(err), DT_OUT)
                band = np.abs(fr - om1/2/np.pi) <= 15
                print(f"spectrum A h=1e-4: fraction of error energy within +-15 Hz of f1 = {np.sum(np.abs(ef[band])**2)/np.sum(np.abs(ef)**2):.4f}")
            print(f"{name} h={h:.4e} rms%={rms:.4e} max%={mx:.4e} Emax/E0={emax:.12f} Eend/E0={eend:.12f}")
            sys.stdout.flush()
    for tgt in (0.5, 0.1):
        best = {}
        for name in meth:
            ok = [h for h in hs if table[(name, h)][0] <= tgt]
            # largest h such that it and all smaller tried h meet target
            hb = None
            for h in hs:
                if table[(name, h)][0] <= tgt: hb = h
                else: break
            best[name] = hb
        print(f"target {tgt}% rms: largest h  A={best['A']}, B={best['B']}, C={best['C']};  B/A={best['B']/best['A'] if best['A'] and best['B'] else None}, C/A={best['C']/best['A'] if best['A'] and best['C'] else None}")

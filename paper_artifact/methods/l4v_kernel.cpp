// L4V's training rollout and its exact gradient, one scenario at a time (l4v_fast.py), and
// the closed-loop execution of a frozen policy.
//
// For each scenario (row) of the batch: its closed-loop training rollout through the
// world model until its own completion (or the slot cap), its loss terms summed in double,
// then the adjoint of the rollout, last slot to first, accumulating the gradient of the
// scenario's loss with respect to its own network.  The arithmetic is that of
// l4v_loss.training_loss and its backward pass (l4v docstring: the loss terms), written out:
//
//   obs  = [q, users - q, d]                           (world.observe)
//   out  = MLP(obs)   (ReLU trunk, linear head)        (nets.BatchedMLP)
//   heading: pi tanh(out0) ("tanh") or atan2(out2, 1 + out0) ("vector"); v = v_max sigmoid(out1)
//   alloc:   none (equal split), softmax(out[head:]) (learned), or a_i ∝ R_i(q) [d_i > 0] (rule)
//   q'   = q + v (cos th, sin th)
//   d'_i = max(d_i - tau f_i log1p(eta xi_i / (sigma2 max(|w_i - q'|^2, delta)^(nu/2))), 0),
//          f_i = N a_i with an allocation, 1 without
//   cost = sum d' + pp relu(|q'_x| + |q'_y| - L)
//
// A scenario's rows never mix with another's: no slot-row is spent after a scenario has
// finished, and a row's numbers do not depend on the batch it is in.  Sums are taken in the
// order written (no -ffast-math, no FMA contraction), so the results depend only on the
// inputs, the compiler's IEEE arithmetic and the C library's transcendental functions.

#include <cmath>
#include <cstdint>
#include <cstring>
#include <algorithm>
#include <vector>

namespace {

constexpr int MAXL = 8;   // layers at most
enum Head { TANH = 0, VECTOR = 1 };
enum Alloc { EQUAL = 0, LEARNED = 1, RULE = 2 };

struct Params {
    int64_t B, N, slots, layers, head, alloc;
    const int64_t* dims;      // layers + 1 sizes: in, hidden..., out
    double v_max, tau, delta, sigma2, eta, area, thr, half_nu, pp, c_v, preact_l2;
    // energy model (energy.ROTARY_WING)
    double P0, Pi, U_tip, v0, d0, rho, s, A;
    int64_t hw() const { return head == TANH ? 2 : 3; }   // outputs before the allocation logits
};

inline void power_and_slope(const Params& p, double v, double& P, double& dP) {
    // energy.propulsion_power at c_v v, and its derivative with respect to v
    const double vb = p.c_v * v, v2 = vb * vb;
    const double v04 = p.v0 * p.v0 * p.v0 * p.v0, v02 = p.v0 * p.v0;
    const double root = std::sqrt(1.0 + v2 * v2 / (4.0 * v04));
    const double induced = std::sqrt(root - v2 / (2.0 * v02));
    const double k = 0.5 * p.d0 * p.rho * p.s * p.A;
    P = p.P0 * (1.0 + 3.0 * v2 / (p.U_tip * p.U_tip)) + p.Pi * induced + k * v2 * vb;
    const double dv2 = 2.0 * vb;
    const double droot = (2.0 * v2 * dv2) / (4.0 * v04) / (2.0 * root);
    const double dinduced = (droot - dv2 / (2.0 * v02)) / (2.0 * induced);
    dP = (p.P0 * 3.0 * dv2 / (p.U_tip * p.U_tip) + p.Pi * dinduced + k * 3.0 * v2) * p.c_v;
}

// y[o] = b[o] + sum_i x[i] W[i, o]  (W row-major [in, out]); zero inputs are skipped
template <typename T>
inline void affine(const T* __restrict__ x, const T* __restrict__ W, const T* __restrict__ b, T* __restrict__ y,
                   int64_t in, int64_t out) {
    for (int64_t o = 0; o < out; ++o) y[o] = 0;
    for (int64_t i = 0; i < in; ++i) {
        const T xi = x[i];
        if (xi == 0) continue;
        const T* w = W + i * out;
        for (int64_t o = 0; o < out; ++o) y[o] += xi * w[o];
    }
    for (int64_t o = 0; o < out; ++o) y[o] += b[o];
}

// gx[i] = sum_o g[o] W[i, o], in eight interleaved partial sums (vectorisable, fixed order)
template <typename T>
inline void affine_t(const T* __restrict__ g, const T* __restrict__ W, T* __restrict__ gx, int64_t in, int64_t out) {
    const int64_t o8 = out - out % 8;
    for (int64_t i = 0; i < in; ++i) {
        const T* w = W + i * out;
        T acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (int64_t o = 0; o < o8; o += 8)
            for (int l = 0; l < 8; ++l) acc[l] += g[o + l] * w[o + l];
        T sum = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
        for (int64_t o = o8; o < out; ++o) sum += g[o] * w[o];
        gx[i] = sum;
    }
}

// dW[i, o] += x[i] g[o] (zero inputs skipped), db[o] += g[o]
template <typename T>
inline void outer_add(const T* __restrict__ x, const T* __restrict__ g, T* __restrict__ dW, T* __restrict__ db,
                      int64_t in, int64_t out) {
    for (int64_t i = 0; i < in; ++i) {
        const T xv = x[i];
        if (xv == 0) continue;
        T* row = dW + i * out;
        for (int64_t o = 0; o < out; ++o) row[o] += xv * g[o];
    }
    for (int64_t o = 0; o < out; ++o) db[o] += g[o];
}

// the network of row r: its layers' weights and biases (and their gradients)
template <typename T>
struct Net {
    const T* W[MAXL];
    const T* b[MAXL];
    int64_t width = 0, hidden = 0;   // the widest layer; the trunk's outputs per slot
    Net(const Params& p, const T* const* Ws, const T* const* bs, int64_t r) {
        for (int64_t k = 0; k < p.layers; ++k) {
            const int64_t in = p.dims[k], out = p.dims[k + 1];
            W[k] = Ws[k] + r * in * out;
            b[k] = bs[k] + r * out;
            if (out > width) width = out;
            if (in > width) width = in;
            if (k > 0) hidden += in;
        }
    }
};

// The MLP forward pass at obs: the head's outputs into out; the trunk's outputs appended to
// hid (if given).  bufa, bufb: scratch of the widest layer.
template <typename T>
inline void forward(const Params& p, const Net<T>& net, const T* obs, T* out, T* bufa, T* bufb,
                    std::vector<T>* hid) {
    const T* x = obs;
    T* y = bufa;
    for (int64_t k = 0; k < p.layers; ++k) {
        const int64_t n = p.dims[k + 1];
        affine(x, net.W[k], net.b[k], k == p.layers - 1 ? out : y, p.dims[k], n);
        if (k < p.layers - 1) {
            for (int64_t o = 0; o < n; ++o) if (y[o] < 0) y[o] = 0;   // relu (NaN stays NaN)
            if (hid) hid->insert(hid->end(), y, y + n);
            x = y;
            y = (y == bufa) ? bufb : bufa;
        }
    }
}

template <typename T>
inline T sigmoid(T x) { return (T)1 / ((T)1 + std::exp(-x)); }

// The per-user xi = 1 rate at distance^2 r2 (the rule's weight), and the world's SNR.
template <typename T>
inline T snr_at(const Params& p, T r2) {
    const T dist2 = r2 < (T)p.delta ? (T)p.delta : r2;
    const T path = p.half_nu == 1.0 ? dist2 : std::pow(dist2, (T)p.half_nu);
    return (T)p.eta / ((T)p.sigma2 * path);
}

// The policy's action at obs from the head's outputs: heading, speed gate, allocation a[N]
// (unused for the equal split).
template <typename T>
inline void act(const Params& p, const T* obs, const T* out, T& th, T& sg, T* a) {
    const int64_t N = p.N;
    th = p.head == TANH ? (T)M_PI * std::tanh(out[0]) : std::atan2(out[2], (T)1 + out[0]);
    sg = sigmoid(out[1]);
    if (p.alloc == LEARNED) {                 // softmax, as torch: shifted by the maximum
        const T* z = out + p.hw();
        T m = z[0];
        for (int64_t i = 1; i < N; ++i) if (z[i] > m) m = z[i];
        T s = 0;
        for (int64_t i = 0; i < N; ++i) { a[i] = std::exp(z[i] - m); s += a[i]; }
        for (int64_t i = 0; i < N; ++i) a[i] = a[i] / s;
    } else if (p.alloc == RULE) {             // l4v.heuristic_allocation
        T total = 0;
        for (int64_t i = 0; i < N; ++i) {
            const T rx = obs[2 + 2 * i], ry = obs[3 + 2 * i];
            const T w = std::log1p(snr_at(p, rx * rx + ry * ry));
            a[i] = obs[2 + 2 * N + i] > 0 ? w : (T)0;
            total += a[i];
        }
        const T div = total < (T)1e-30 ? (T)1e-30 : total;
        for (int64_t i = 0; i < N; ++i) a[i] = total > 0 ? a[i] / div : (T)1 / (T)N;
    }
}

template <typename T>
inline void observe(const Params& p, const T* users, const T* q, const T* d, T* obs) {
    obs[0] = q[0]; obs[1] = q[1];
    for (int64_t i = 0; i < p.N; ++i) {
        obs[2 + 2 * i] = users[2 * i] - q[0];
        obs[3 + 2 * i] = users[2 * i + 1] - q[1];
        obs[2 + 2 * p.N + i] = d[i];
    }
}

// One world step in place (q, d) from the action; rates[i] = the slot's service rate.
// Returns the total backlog after the slot.
template <typename T>
inline T step(const Params& p, const T* users, const T* xi, T th, T speed, const T* a, T* q, T* d, T* rates) {
    q[0] = q[0] + speed * std::cos(th);
    q[1] = q[1] + speed * std::sin(th);
    T dsum = 0;
    for (int64_t i = 0; i < p.N; ++i) {
        const T rx = users[2 * i] - q[0], ry = users[2 * i + 1] - q[1];
        T snr = snr_at(p, rx * rx + ry * ry);
        if (xi) snr *= xi[i];
        T rate = std::log1p(snr);
        if (p.alloc != EQUAL) rate = (T)p.N * a[i] * rate;
        if (rates) rates[i] = rate;
        const T dn = d[i] - (T)p.tau * rate;
        d[i] = dn > 0 ? dn : (T)0;
        dsum += d[i];
    }
    return dsum;
}

template <typename T>
inline T wrap(T x) {   // into [-pi, pi), as torch.remainder(x + pi, 2 pi) - pi
    const T two_pi = (T)(2 * M_PI);
    T r = std::fmod(x + (T)M_PI, two_pi);
    if (r < 0) r += two_pi;
    return r - (T)M_PI;
}

// Row r's training rollout (its network net, its users, start q0, demand d0, fading xi
// [slots, N] or null) and, with grad, the gradient of its loss added into dWr, dbr (the row's
// own [in, out] and [out] blocks).  tr: the five loss-term sums; returns the loss.
// The per-slot records of a rollout, reused from row to row (their memory is allocated once).
template <typename T>
struct Scratch {
    std::vector<T> obs_s, hid_s, out_s, a_s, th_s, q_s, d_s;
};

template <typename T>
double train_row(const Params& p, const Net<T>& net, const T* users, const T* q0, const T* d0, const T* xi,
                 double scale, double gamma, double beta, double* tr, T* const* dWr, T* const* dbr, bool grad,
                 Scratch<T>& sc) {
    const int64_t N = p.N, L = p.layers, S = p.dims[0], O = p.dims[L], H = p.hw();
    const bool alloc = p.alloc != EQUAL;

    // per slot: the observation, the trunk's outputs, the head's outputs, the allocation,
    // the heading, the position and backlog before the slot
    std::vector<T>&obs_s = sc.obs_s, &hid_s = sc.hid_s, &out_s = sc.out_s, &a_s = sc.a_s, &th_s = sc.th_s,
                  &q_s = sc.q_s, &d_s = sc.d_s;
    for (auto* v : {&obs_s, &hid_s, &out_s, &a_s, &th_s, &q_s, &d_s}) v->clear();   // capacity kept

    std::vector<T> q(2), d(N), obs(S), out(O), a(N, 0), bufa(net.width), bufb(net.width);
    q[0] = q0[0]; q[1] = q0[1];
    for (int64_t i = 0; i < N; ++i) d[i] = d0[i];
    double executed = 0, stage = 0, preact = 0, smooth = 0, energy = 0;
    T hprev = 0;
    int64_t t = 0;
    for (; t < p.slots; ++t) {
        observe(p, users, q.data(), d.data(), obs.data());
        obs_s.insert(obs_s.end(), obs.begin(), obs.end());
        q_s.insert(q_s.end(), q.begin(), q.end());
        d_s.insert(d_s.end(), d.begin(), d.end());
        forward(p, net, obs.data(), out.data(), bufa.data(), bufb.data(), &hid_s);
        out_s.insert(out_s.end(), out.begin(), out.end());
        T th, sg;
        act(p, obs.data(), out.data(), th, sg, a.data());
        if (alloc) a_s.insert(a_s.end(), a.begin(), a.end());
        th_s.push_back(th);
        const T speed = (T)p.v_max * sg;
        const T dsum = step(p, users, xi ? xi + t * N : nullptr, th, speed, a.data(), q.data(), d.data(),
                            (T*)nullptr);
        double cost = (double)dsum;
        if (p.pp != 0) {
            const double e = (double)(std::fabs(q[0]) + std::fabs(q[1])) - p.area;
            if (e > 0) cost += p.pp * e;
        }
        executed += 1;
        stage += cost;
        if (p.head == TANH) preact += (double)out[0] * (double)out[0];
        if (t > 0) {
            T dh = th - hprev;
            if (p.head == VECTOR) dh = wrap(dh);
            smooth += (double)dh * (double)dh;
        }
        if (gamma != 0) {
            double P, dP;
            power_and_slope(p, (double)speed, P, dP);
            energy += P * p.tau;
        }
        hprev = th;
        if ((double)dsum < p.thr) { ++t; break; }
    }
    const int64_t T_ = t;
    const double preact_l2 = p.head == TANH ? p.preact_l2 : 0.0;
    const double c_smooth = beta != 0 ? beta / (executed - 1 > 1 ? executed - 1 : 1) : 0.0;
    double loss = scale * stage + preact_l2 * preact + c_smooth * smooth;
    if (gamma != 0) loss += gamma * energy;
    tr[0] = executed; tr[1] = stage; tr[2] = preact; tr[3] = smooth; tr[4] = energy;
    if (!grad) return loss;

    // the adjoint, last slot to first: lq, ld w.r.t. the state after the slot, lth w.r.t.
    // the slot's heading through the next slot's smoothness term
    std::vector<T> lq(2, 0), ld(N, 0), ldp(N), la(N), gx(net.width), g(net.width);
    T lth = 0;
    const T pi = (T)M_PI;
    for (int64_t s = T_ - 1; s >= 0; --s) {
        const T* qs = &q_s[s * 2];
        const T* ds = &d_s[s * N];
        const T* os = &out_s[s * O];
        const T* obs0 = &obs_s[s * S];
        const T* as = alloc ? &a_s[s * N] : nullptr;
        const T* xis = xi ? xi + s * N : nullptr;
        const T th = th_s[s];
        const T sg = sigmoid(os[1]);
        const T speed = (T)p.v_max * sg;
        const T cth = std::cos(th), sth = std::sin(th);
        const T qn0 = qs[0] + speed * cth, qn1 = qs[1] + speed * sth;
        const T ws = (T)scale;
        for (int64_t i = 0; i < N; ++i) ld[i] += ws;
        if (p.pp != 0) {
            const double e = (double)(std::fabs(qn0) + std::fabs(qn1)) - p.area;
            if (e > 0) {
                const T c = (T)(scale * p.pp);
                lq[0] += c * (qn0 > 0 ? (T)1 : qn0 < 0 ? (T)-1 : (T)0);
                lq[1] += c * (qn1 > 0 ? (T)1 : qn1 < 0 ? (T)-1 : (T)0);
            }
        }
        for (int64_t i = 0; i < N; ++i) {
            const T rx = users[2 * i] - qn0, ry = users[2 * i + 1] - qn1;
            const T r2 = rx * rx + ry * ry;
            const T dist2 = r2 < (T)p.delta ? (T)p.delta : r2;
            T snr = snr_at(p, r2);
            if (xis) snr *= xis[i];
            const T lg = std::log1p(snr);
            const T f = alloc ? (T)N * as[i] : (T)1;
            const T dd = ds[i] - (T)p.tau * (alloc ? f * lg : lg);
            const T ldd = dd >= 0 ? ld[i] : (T)0;
            ldp[i] = ldd;
            const T lrate = -(T)p.tau * ldd;
            if (alloc) la[i] = lrate * (T)N * lg;
            const T lsnr = lrate * f / ((T)1 + snr);
            const T ldist = r2 >= (T)p.delta ? lsnr * (T)(-p.half_nu) * snr / dist2 : (T)0;
            lq[0] -= (T)2 * rx * ldist;      // rel = users - q'
            lq[1] -= (T)2 * ry * ldist;
        }
        T lspeed = lq[0] * cth + lq[1] * sth;
        T lth_s = lth + speed * (lq[1] * cth - lq[0] * sth);
        lth = 0;
        if (s > 0 && c_smooth != 0) {
            T dh = th - th_s[s - 1];
            if (p.head == VECTOR) dh = wrap(dh);
            const T gsm = (T)(2.0 * c_smooth) * dh;
            lth_s += gsm;
            lth = -gsm;
        }
        if (gamma != 0) {
            double P, dP;
            power_and_slope(p, (double)speed, P, dP);
            lspeed += (T)(gamma * p.tau * dP);
        }
        // the head
        for (int64_t o = 0; o < O; ++o) g[o] = 0;
        if (p.head == TANH) {
            const T tz = std::tanh(os[0]);
            g[0] = lth_s * pi * ((T)1 - tz * tz) + (T)(2.0 * preact_l2) * os[0];
        } else {
            const T u = (T)1 + os[0], v = os[2], n2 = u * u + v * v;
            g[0] = lth_s * (-v / n2);
            g[2] = lth_s * (u / n2);
        }
        g[1] = lspeed * (T)p.v_max * sg * ((T)1 - sg);
        T sa = 0;
        if (alloc) for (int64_t i = 0; i < N; ++i) sa += as[i] * la[i];
        if (p.alloc == LEARNED)
            for (int64_t i = 0; i < N; ++i) g[H + i] = as[i] * (la[i] - sa);
        // the MLP, last layer first; layer k's input is the observation (k = 0) or the
        // stored output of layer k - 1
        int64_t off = net.hidden;
        for (int64_t k = L - 1; k >= 0; --k) {
            const int64_t in = p.dims[k], out_k = p.dims[k + 1];
            const T* xin;
            if (k == 0) {
                xin = obs0;
            } else {
                off -= in;
                xin = &hid_s[s * net.hidden + off];
            }
            outer_add(xin, g.data(), dWr[k], dbr[k], in, out_k);
            affine_t(g.data(), net.W[k], gx.data(), in, out_k);
            if (k > 0)
                for (int64_t i = 0; i < in; ++i) g[i] = xin[i] > 0 ? gx[i] : (T)0;
            else
                for (int64_t i = 0; i < in; ++i) g[i] = gx[i];
        }
        // the observation [q, users - q, d]
        T gq0 = g[0], gq1 = g[1];
        for (int64_t i = 0; i < N; ++i) { gq0 -= g[2 + 2 * i]; gq1 -= g[3 + 2 * i]; }
        if (p.alloc == RULE) {   // the rule's allocation depends on the observed distances
            T total = 0;
            for (int64_t i = 0; i < N; ++i) {
                const T rx = obs0[2 + 2 * i], ry = obs0[3 + 2 * i];
                if (obs0[2 + 2 * N + i] > 0) total += std::log1p(snr_at(p, rx * rx + ry * ry));
            }
            if (total > 0) {
                const T div = total < (T)1e-30 ? (T)1e-30 : total;
                const bool clamped = total < (T)1e-30;
                for (int64_t i = 0; i < N; ++i) {
                    if (!(obs0[2 + 2 * N + i] > 0)) continue;
                    const T lw = clamped ? la[i] / div : (la[i] - sa) / div;
                    const T rx = obs0[2 + 2 * i], ry = obs0[3 + 2 * i];
                    const T r2 = rx * rx + ry * ry;
                    const T dist2 = r2 < (T)p.delta ? (T)p.delta : r2;
                    const T snr = snr_at(p, r2);
                    const T ldist = r2 >= (T)p.delta ? lw / ((T)1 + snr) * (T)(-p.half_nu) * snr / dist2 : (T)0;
                    gq0 -= (T)2 * rx * ldist;
                    gq1 -= (T)2 * ry * ldist;
                }
            }
        }
        lq[0] += gq0;
        lq[1] += gq1;
        for (int64_t i = 0; i < N; ++i) ld[i] = ldp[i] + g[2 + 2 * N + i];
    }
    return loss;
}

// One update of row r, in place, as l4v_train.train does it on the eager path: the gradient
// clipped to global norm clip (nets.clip_grad_norm_per_scenario), then one AdamW step
// (nets.MaskedAdam: decoupled weight decay, bias corrections from the row's own step count).
// params, m, v: the row's blocks of every parameter in the order W1, b1, W2, b2, ...
template <typename T>
void adam_row(const Params& p, T* const* params, T* const* m, T* const* v, T* const* g, const int64_t* sizes,
              int64_t& steps, const double* a) {
    const double lr = a[0], b1 = a[1], b2 = a[2], eps = a[3], wd = a[4], clip = a[5];
    const int64_t np = 2 * p.layers;
    T norm2 = 0;
    for (int64_t k = 0; k < np; ++k) {
        T s = 0;
        for (int64_t i = 0; i < sizes[k]; ++i) s += g[k][i] * g[k][i];
        norm2 += s;
    }
    T coef = (T)clip / (std::sqrt(norm2) + (T)1e-6);
    if (coef > (T)1) coef = (T)1;
    steps += 1;
    const double t = (double)steps;
    const T bc1 = (T)(1.0 - std::pow(b1, t));
    const T bc2_sqrt = (T)std::sqrt(1.0 - std::pow(b2, t));
    const T step = (T)lr / bc1;
    for (int64_t k = 0; k < np; ++k) {
        T* P = params[k];
        T* M = m[k];
        T* V = v[k];
        for (int64_t i = 0; i < sizes[k]; ++i) {
            const T gi = g[k][i] * coef;
            M[i] = M[i] * (T)b1 + gi * (T)(1 - b1);
            V[i] = V[i] * (T)b2 + (T)(1 - b2) * gi * gi;
            T pi = P[i];
            if (wd != 0) pi = pi * (T)(1 - lr * wd);
            P[i] = pi - step * M[i] / (std::sqrt(V[i]) / bc2_sqrt + (T)eps);
        }
    }
}

template <typename T>
bool all_finite(const T* const* g, const int64_t* sizes, int64_t np) {
    for (int64_t k = 0; k < np; ++k)
        for (int64_t i = 0; i < sizes[k]; ++i)
            if (!std::isfinite(g[k][i])) return false;
    return true;
}

// One training update of the rows idx (l4v_train.train with a fused step): each row's
// rollout and gradient, then for a row whose loss and gradient are finite the clipped AdamW
// step in place (a row that is not finite is left as it was, flagged in finite).  xi: the
// fading of the rows idx in their order ([nidx, slots, N]) or null.
template <typename T>
void train_step(const Params& p, T* const* W, T* const* b, const T* users, const T* start, const T* demand,
                const T* xi, const double* scale, const double* gamma, const double* beta, const int64_t* idx,
                int64_t nidx, const double* adam, T* const* m, T* const* v, int64_t* steps, double* loss,
                double* executed, int64_t* finite) {
    const int64_t L = p.layers, np = 2 * L;
    int64_t sizes[2 * MAXL];
    for (int64_t k = 0; k < L; ++k) {
        sizes[2 * k] = p.dims[k] * p.dims[k + 1];
        sizes[2 * k + 1] = p.dims[k + 1];
    }
    Scratch<T> sc;
    std::vector<std::vector<T>> grads(np);
    for (int64_t k = 0; k < np; ++k) grads[k].resize(sizes[k]);
    const T* cW[MAXL];
    const T* cb[MAXL];
    for (int64_t k = 0; k < L; ++k) { cW[k] = W[k]; cb[k] = b[k]; }
    for (int64_t j = 0; j < nidx; ++j) {
        const int64_t r = idx[j];
        const Net<T> net(p, cW, cb, r);
        T* gptr[2 * MAXL];
        T* dWr[MAXL];
        T* dbr[MAXL];
        for (int64_t k = 0; k < np; ++k) {
            std::fill(grads[k].begin(), grads[k].end(), (T)0);
            gptr[k] = grads[k].data();
        }
        for (int64_t k = 0; k < L; ++k) { dWr[k] = gptr[2 * k]; dbr[k] = gptr[2 * k + 1]; }
        double tr[5];
        const double l = train_row<T>(p, net, users + r * p.N * 2, start + r * 2, demand + r * p.N,
                                      xi ? xi + j * p.slots * p.N : nullptr, scale[r], gamma[r], beta[r], tr, dWr,
                                      dbr, true, sc);
        loss[j] = l;
        executed[j] = tr[0];
        const bool ok = std::isfinite((T)l) && all_finite<T>(gptr, sizes, np);
        finite[j] = ok;
        if (!ok) continue;
        T* pr[2 * MAXL];
        T* mr[2 * MAXL];
        T* vr[2 * MAXL];
        for (int64_t k = 0; k < L; ++k) {
            pr[2 * k] = W[k] + r * sizes[2 * k];
            pr[2 * k + 1] = b[k] + r * sizes[2 * k + 1];
        }
        for (int64_t k = 0; k < np; ++k) {
            mr[k] = m[k] + r * sizes[k];
            vr[k] = v[k] + r * sizes[k];
        }
        adam_row<T>(p, pr, mr, vr, gptr, sizes, steps[r], adam);
    }
}

// The executed mission of a frozen policy, as world.closed_loop_rollout runs it: after its
// completion a scenario hovers (speed 0), is no longer served and its state no longer
// changes, while the policy still acts on its frozen observation; with stop_when_done the
// loop ends once every scenario has finished, and every array is padded with the final
// state (speed 0, no service, the other controls held).  Outputs: positions [B, slots+1, 2],
// backlog [B, slots+1, N], rates [B, slots, N], speed, heading, z (tanh heading only)
// [B, slots], alloc [B, slots, N] (with an allocation only).
template <typename T>
void execute(const Params& p, const T* const* W, const T* const* b, const T* users_all, const T* start,
             const T* demand, const T* xi_all, int stop_when_done, T* pos, T* backlog, T* rates, T* speed_out,
             T* heading_out, T* z_out, T* alloc_out) {
    const int64_t N = p.N, S = p.dims[0], O = p.dims[p.layers], TT = p.slots;
    const bool alloc = p.alloc != EQUAL;
    std::vector<int64_t> finished(p.B);
    bool all_done = true;
    for (int64_t r = 0; r < p.B; ++r) {
        const Net<T> net(p, W, b, r);
        std::vector<T> obs(S), out(O), a(N, 0), af(N, 0), bufa(net.width), bufb(net.width), q(2), d(N);
        const T* users = users_all + r * N * 2;
        const T* xi = xi_all ? xi_all + r * TT * N : nullptr;
        T* P = pos + r * (TT + 1) * 2;
        T* D = backlog + r * (TT + 1) * N;
        T* R = rates + r * TT * N;
        q[0] = start[r * 2]; q[1] = start[r * 2 + 1];
        for (int64_t i = 0; i < N; ++i) d[i] = demand[r * N + i];
        P[0] = q[0]; P[1] = q[1];
        for (int64_t i = 0; i < N; ++i) D[i] = d[i];
        bool done = false, frozen_known = false;
        T zf = 0, thf = 0;
        int64_t tc = TT;
        for (int64_t t = 0; t < TT; ++t) {
            T th, sg;
            if (done) {      // the policy acts on the frozen observation: the same action every slot
                if (!frozen_known) {
                    observe(p, users, q.data(), d.data(), obs.data());
                    forward(p, net, obs.data(), out.data(), bufa.data(), bufb.data(), (std::vector<T>*)nullptr);
                    act(p, obs.data(), out.data(), thf, sg, af.data());
                    zf = out[0];
                    frozen_known = true;
                }
                if (z_out) z_out[r * TT + t] = zf;
                heading_out[r * TT + t] = thf;
                speed_out[r * TT + t] = 0;
                if (alloc) for (int64_t i = 0; i < N; ++i) alloc_out[(r * TT + t) * N + i] = af[i];
                for (int64_t i = 0; i < N; ++i) R[t * N + i] = 0;
            } else {
                observe(p, users, q.data(), d.data(), obs.data());
                forward(p, net, obs.data(), out.data(), bufa.data(), bufb.data(), (std::vector<T>*)nullptr);
                act(p, obs.data(), out.data(), th, sg, a.data());
                const T speed = (T)p.v_max * sg;
                if (z_out) z_out[r * TT + t] = out[0];
                heading_out[r * TT + t] = th;
                speed_out[r * TT + t] = speed;
                if (alloc) for (int64_t i = 0; i < N; ++i) alloc_out[(r * TT + t) * N + i] = a[i];
                const T dsum = step(p, users, xi ? xi + t * N : nullptr, th, speed, a.data(), q.data(), d.data(),
                                    R + t * N);
                if ((double)dsum < p.thr) { done = true; tc = t + 1; }
            }
            P[(t + 1) * 2] = q[0]; P[(t + 1) * 2 + 1] = q[1];
            for (int64_t i = 0; i < N; ++i) D[(t + 1) * N + i] = d[i];
        }
        finished[r] = tc;
        if (!done) all_done = false;
    }
    if (stop_when_done && all_done && p.B > 0) {   // the loop ended at the last completion: padded
        int64_t end = 0;
        for (int64_t r = 0; r < p.B; ++r) if (finished[r] > end) end = finished[r];
        for (int64_t r = 0; r < p.B; ++r)
            for (int64_t t = end; t < TT; ++t) {
                heading_out[r * TT + t] = heading_out[r * TT + end - 1];
                if (z_out) z_out[r * TT + t] = z_out[r * TT + end - 1];
                if (alloc)
                    for (int64_t i = 0; i < N; ++i)
                        alloc_out[(r * TT + t) * N + i] = alloc_out[(r * TT + end - 1) * N + i];
            }
    }
}

}  // namespace

extern "C" {

// ints: B, N, slots, layers, head, alloc; consts: v_max, tau, delta, sigma2, eta, area, thr,
// half_nu, pp, c_v, preact_l2, P0, Pi, U_tip, v0, d0, rho, s, A
#define L4V_PARAMS(n, dims, c)                                                                           \
    Params p{n[0], n[1], n[2], n[3], n[4], n[5], dims, c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], \
             c[9], c[10], c[11], c[12], c[13], c[14], c[15], c[16], c[17], c[18]}

#define L4V_TRAIN(NAME, T)                                                                                   \
    int NAME(const int64_t* n, const int64_t* dims, const double* c, const T* const* W, const T* const* b,  \
             const T* users, const T* start, const T* demand, const T* xi, const double* scale,             \
             const double* gamma, const double* beta, double* terms, double* loss, T* const* dW,            \
             T* const* db, int grad) {                                                                       \
        if (n[3] > MAXL) return 1;                                                                          \
        L4V_PARAMS(n, dims, c);                                                                              \
        Scratch<T> sc;                                                                                       \
        for (int64_t r = 0; r < p.B; ++r) {                                                                  \
            const Net<T> net(p, W, b, r);                                                                    \
            T* dWr[MAXL];                                                                                    \
            T* dbr[MAXL];                                                                                    \
            for (int64_t k = 0; k < p.layers && grad; ++k) {                                                 \
                dWr[k] = dW[k] + r * p.dims[k] * p.dims[k + 1];                                              \
                dbr[k] = db[k] + r * p.dims[k + 1];                                                          \
            }                                                                                                \
            loss[r] = train_row<T>(p, net, users + r * p.N * 2, start + r * 2, demand + r * p.N,             \
                                   xi ? xi + r * p.slots * p.N : nullptr, scale[r], gamma[r], beta[r],       \
                                   terms + r * 5, dWr, dbr, grad != 0, sc);                                  \
        }                                                                                                    \
        return 0;                                                                                            \
    }
L4V_TRAIN(l4v_rollout_f32, float)
L4V_TRAIN(l4v_rollout_f64, double)

#define L4V_STEP(NAME, T)                                                                                    \
    int NAME(const int64_t* n, const int64_t* dims, const double* c, T* const* W, T* const* b,              \
             const T* users, const T* start, const T* demand, const T* xi, const double* scale,             \
             const double* gamma, const double* beta, const int64_t* idx, int64_t nidx, const double* adam, \
             T* const* m, T* const* v, int64_t* steps, double* loss, double* executed, int64_t* finite) {   \
        if (n[3] > MAXL) return 1;                                                                          \
        L4V_PARAMS(n, dims, c);                                                                              \
        train_step<T>(p, W, b, users, start, demand, xi, scale, gamma, beta, idx, nidx, adam, m, v, steps,  \
                      loss, executed, finite);                                                               \
        return 0;                                                                                            \
    }
L4V_STEP(l4v_step_f32, float)
L4V_STEP(l4v_step_f64, double)

#define L4V_EXECUTE(NAME, T)                                                                                 \
    int NAME(const int64_t* n, const int64_t* dims, const double* c, const T* const* W, const T* const* b,  \
             const T* users, const T* start, const T* demand, const T* xi, int stop_when_done, T* pos,      \
             T* backlog, T* rates, T* speed, T* heading, T* z, T* alloc) {                                   \
        if (n[3] > MAXL) return 1;                                                                          \
        L4V_PARAMS(n, dims, c);                                                                              \
        execute<T>(p, W, b, users, start, demand, xi, stop_when_done, pos, backlog, rates, speed, heading, z, \
                   alloc);                                                                                   \
        return 0;                                                                                            \
    }
L4V_EXECUTE(l4v_execute_f32, float)
L4V_EXECUTE(l4v_execute_f64, double)

}

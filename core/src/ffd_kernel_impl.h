// Internal: the FFD apply kernel, written once over an 8-lane vector type V that the including
// translation unit defines (ffd_kernel_avx2.cpp: __m256 with FMA; ffd_kernel_portable.cpp: float[8]).
// Include it inside an anonymous namespace after defining V, Mask, Fma, Select, Sqrt, Min, Max,
// LoadAoS8, StoreAoS8, AnyTrue and LaneTrue.
//
// Per group of up to 8 evaluation slots sharing a cell (BindFfd sorts by cell), with r the position
// in the cell and x = 2r − 1:
//   weights  N_q(x) by Horner from the per-cell tables (and dN_q/ds for normals),
//   F   = Σ_i N_i(s) Σ_j N_j(t) Σ_k N_k(u) P_ijk            (control points broadcast to all lanes),
//   M   = [∂F/∂s ∂F/∂t ∂F/∂u],  J = M A⁻¹ with A = [S T U],
//   n'  ∝ cof(J) n = det(A)⁻¹ cof(M) Aᵀ n                    (job.h's Cofactor, Cramer's rule).
// Every lane is computed by the same instructions whatever the group it falls in, so any split of
// the slots gives the same bits.

inline void LoadLanes(const float* p, std::size_t n, float* lanes) {
  for (std::size_t l = 0; l < 8; ++l) lanes[l] = p[l < n ? l : n - 1];
}

// Loads xyz of slots [slot, slot+n) through the order table (AoS, output order) into lanes.
inline void LoadXyz(const float* base, const std::uint32_t* order, std::size_t slot, std::size_t n,
                    bool contiguous, V& x, V& y, V& z) {
  if (contiguous) {
    LoadAoS8(base + 3 * (order ? order[slot] : slot), x, y, z);
    return;
  }
  alignas(32) float lx[8], ly[8], lz[8];
  for (std::size_t l = 0; l < 8; ++l) {
    const std::size_t i = slot + (l < n ? l : n - 1);
    const float* p = base + 3 * static_cast<std::size_t>(order ? order[i] : i);
    lx[l] = p[0];
    ly[l] = p[1];
    lz[l] = p[2];
  }
  x = V::Load(lx);
  y = V::Load(ly);
  z = V::Load(lz);
}

inline void StoreXyz(float* base, const std::uint32_t* order, std::size_t slot, std::size_t n,
                     bool contiguous, V x, V y, V z) {
  if (contiguous) {
    StoreAoS8(base + 3 * (order ? order[slot] : slot), x, y, z);
    return;
  }
  alignas(32) float lx[8], ly[8], lz[8];
  x.Store(lx);
  y.Store(ly);
  z.Store(lz);
  for (std::size_t l = 0; l < n; ++l) {
    const std::size_t i = slot + l;
    float* p = base + 3 * static_cast<std::size_t>(order ? order[i] : i);
    p[0] = lx[l];
    p[1] = ly[l];
    p[2] = lz[l];
  }
}

// Basis values of one axis at x by Horner: w[q] = Σ_p c[q·O + p] x^p (c has O coefficients per
// function; derivative tables use the first O−1).
template <int ORD>
inline void Weights(const float* c, int o, int terms, V x, V* w) {
  const int O = ORD ? ORD : o;
  const int P = terms;
  for (int q = 0; q < O; ++q) {
    const float* cq = c + q * O;
    V acc = V::Set(cq[P - 1]);
    for (int p = P - 2; p >= 0; --p) acc = Fma(acc, x, V::Set(cq[p]));
    w[q] = acc;
  }
}

template <int ORD, bool NORMALS>
void Group(const KernelArgs& a, std::size_t slot, std::size_t n, std::uint32_t packed) {
  const int O0 = ORD ? ORD : a.order[0];
  const int O1 = ORD ? ORD : a.order[1];
  const int O2 = ORD ? ORD : a.order[2];
  const int ci = static_cast<int>(packed & 1023u);
  const int cj = static_cast<int>((packed >> 10) & 1023u);
  const int ck = static_cast<int>((packed >> 20) & 1023u);

  V s, t, u;
  if (n == 8) {
    s = V::Load(a.s + slot);
    t = V::Load(a.t + slot);
    u = V::Load(a.u + slot);
  } else {
    alignas(32) float l[8];
    LoadLanes(a.s + slot, n, l);
    s = V::Load(l);
    LoadLanes(a.t + slot, n, l);
    t = V::Load(l);
    LoadLanes(a.u + slot, n, l);
    u = V::Load(l);
  }
  const V zero = V::Set(0.0f), one = V::Set(1.0f);
  V cs = s, ct = t, cu = u;
  if (a.outside != 1) {
    cs = Min(Max(s, zero), one);
    ct = Min(Max(t, zero), one);
    cu = Min(Max(u, zero), one);
  }
  // x = 2(c·cells − cell) − 1.
  const V xs = Fma(cs, V::Set(2.0f * static_cast<float>(a.cells[0])), V::Set(-2.0f * static_cast<float>(ci) - 1.0f));
  const V xt = Fma(ct, V::Set(2.0f * static_cast<float>(a.cells[1])), V::Set(-2.0f * static_cast<float>(cj) - 1.0f));
  const V xu = Fma(cu, V::Set(2.0f * static_cast<float>(a.cells[2])), V::Set(-2.0f * static_cast<float>(ck) - 1.0f));

  V ws[kMaxOrder], wt[kMaxOrder], wu[kMaxOrder];
  V dws[kMaxOrder], dwt[kMaxOrder], dwu[kMaxOrder];
  Weights<ORD>(a.basis[0] + ci * O0 * O0, O0, O0, xs, ws);
  Weights<ORD>(a.basis[1] + cj * O1 * O1, O1, O1, xt, wt);
  Weights<ORD>(a.basis[2] + ck * O2 * O2, O2, O2, xu, wu);
  if (NORMALS) {
    Weights<ORD>(a.dbasis[0] + ci * O0 * O0, O0, O0 - 1, xs, dws);
    Weights<ORD>(a.dbasis[1] + cj * O1 * O1, O1, O1 - 1, xt, dwt);
    Weights<ORD>(a.dbasis[2] + ck * O2 * O2, O2, O2 - 1, xu, dwu);
  }

  const std::size_t si = static_cast<std::size_t>(a.stride_i), sj = static_cast<std::size_t>(a.stride_j);
  const float* base = a.control_points + 3 * (static_cast<std::size_t>(ci) * si + static_cast<std::size_t>(cj) * sj +
                                              static_cast<std::size_t>(ck));
  V Fx = zero, Fy = zero, Fz = zero;
  V Fsx = zero, Fsy = zero, Fsz = zero, Ftx = zero, Fty = zero, Ftz = zero, Fux = zero, Fuy = zero, Fuz = zero;
  for (int i = 0; i < O0; ++i) {
    V Rx = zero, Ry = zero, Rz = zero;
    V Rtx = zero, Rty = zero, Rtz = zero, Rux = zero, Ruy = zero, Ruz = zero;
    for (int j = 0; j < O1; ++j) {
      const float* p = base + 3 * (static_cast<std::size_t>(i) * si + static_cast<std::size_t>(j) * sj);
      V Qx = wu[0] * V::Bcast(p + 0), Qy = wu[0] * V::Bcast(p + 1), Qz = wu[0] * V::Bcast(p + 2);
      V Qux = zero, Quy = zero, Quz = zero;
      if (NORMALS) {
        Qux = dwu[0] * V::Bcast(p + 0);
        Quy = dwu[0] * V::Bcast(p + 1);
        Quz = dwu[0] * V::Bcast(p + 2);
      }
      for (int k = 1; k < O2; ++k) {
        const V px = V::Bcast(p + 3 * k), py = V::Bcast(p + 3 * k + 1), pz = V::Bcast(p + 3 * k + 2);
        Qx = Fma(wu[k], px, Qx);
        Qy = Fma(wu[k], py, Qy);
        Qz = Fma(wu[k], pz, Qz);
        if (NORMALS) {
          Qux = Fma(dwu[k], px, Qux);
          Quy = Fma(dwu[k], py, Quy);
          Quz = Fma(dwu[k], pz, Quz);
        }
      }
      Rx = Fma(wt[j], Qx, Rx);
      Ry = Fma(wt[j], Qy, Ry);
      Rz = Fma(wt[j], Qz, Rz);
      if (NORMALS) {
        Rtx = Fma(dwt[j], Qx, Rtx);
        Rty = Fma(dwt[j], Qy, Rty);
        Rtz = Fma(dwt[j], Qz, Rtz);
        Rux = Fma(wt[j], Qux, Rux);
        Ruy = Fma(wt[j], Quy, Ruy);
        Ruz = Fma(wt[j], Quz, Ruz);
      }
    }
    Fx = Fma(ws[i], Rx, Fx);
    Fy = Fma(ws[i], Ry, Fy);
    Fz = Fma(ws[i], Rz, Fz);
    if (NORMALS) {
      Fsx = Fma(dws[i], Rx, Fsx);
      Fsy = Fma(dws[i], Ry, Fsy);
      Fsz = Fma(dws[i], Rz, Fsz);
      Ftx = Fma(ws[i], Rtx, Ftx);
      Fty = Fma(ws[i], Rty, Fty);
      Ftz = Fma(ws[i], Rtz, Ftz);
      Fux = Fma(ws[i], Rux, Fux);
      Fuy = Fma(ws[i], Ruy, Fuy);
      Fuz = Fma(ws[i], Ruz, Fuz);
    }
  }

  const bool contiguous =
      n == 8 && (a.order_out == nullptr || a.order_out[slot + 7] - a.order_out[slot] == 7u);
  Mask inside = AllTrue();
  if (a.outside != 1) {
    inside = (s == cs) & (t == ct) & (u == cu);
    if (AnyFalse(inside)) {
      const float* A = a.axes;
      auto X = [&](V ls, V lt, V lu, int c) {
        return Fma(V::Set(A[6 + c]), lu, Fma(V::Set(A[3 + c]), lt, Fma(V::Set(A[c]), ls, V::Set(a.origin[c]))));
      };
      const V px = X(s, t, u, 0), py = X(s, t, u, 1), pz = X(s, t, u, 2);
      if (a.outside == 0) {
        Fx = Select(inside, Fx, px);
        Fy = Select(inside, Fy, py);
        Fz = Select(inside, Fz, pz);
      } else {
        const V cx = X(cs, ct, cu, 0), cy = X(cs, ct, cu, 1), cz = X(cs, ct, cu, 2);
        const V dx = px - cx, dy = py - cy, dz = pz - cz;
        const V dist = Sqrt(Fma(dx, dx, Fma(dy, dy, dz * dz)));
        const V y = Min(dist * V::Set(1.0f / a.falloff), one);
        const V w = one - y * y * (V::Set(3.0f) - V::Set(2.0f) * y);  // 1 − smoothstep(0, d, dist)
        Fx = Select(inside, Fx, Fma(w, Fx - cx, px));
        Fy = Select(inside, Fy, Fma(w, Fy - cy, py));
        Fz = Select(inside, Fz, Fma(w, Fz - cz, pz));
      }
    }
  }
  StoreXyz(a.out_positions, a.order_out, slot, n, contiguous, Fx, Fy, Fz);

  if (NORMALS) {
    V nx, ny, nz;
    LoadXyz(a.in_normals, a.order_out, slot, n, contiguous, nx, ny, nz);
    const float* B = a.axes_t;  // sign(det A)·Aᵀ, row-major
    const V mx = Fma(V::Set(B[2]), nz, Fma(V::Set(B[1]), ny, V::Set(B[0]) * nx));
    const V my = Fma(V::Set(B[5]), nz, Fma(V::Set(B[4]), ny, V::Set(B[3]) * nx));
    const V mz = Fma(V::Set(B[8]), nz, Fma(V::Set(B[7]), ny, V::Set(B[6]) * nx));
    // cof(M) = [Ft×Fu, Fu×Fs, Fs×Ft]; n' = cof(M)·m.
    const V c0x = Fty * Fuz - Ftz * Fuy, c0y = Ftz * Fux - Ftx * Fuz, c0z = Ftx * Fuy - Fty * Fux;
    const V c1x = Fuy * Fsz - Fuz * Fsy, c1y = Fuz * Fsx - Fux * Fsz, c1z = Fux * Fsy - Fuy * Fsx;
    const V c2x = Fsy * Ftz - Fsz * Fty, c2y = Fsz * Ftx - Fsx * Ftz, c2z = Fsx * Fty - Fsy * Ftx;
    V ox = Fma(c2x, mz, Fma(c1x, my, c0x * mx));
    V oy = Fma(c2y, mz, Fma(c1y, my, c0y * mx));
    V oz = Fma(c2z, mz, Fma(c1z, my, c0z * mx));
    const V len2 = Fma(ox, ox, Fma(oy, oy, oz * oz));
    const Mask ok = len2 > zero;
    const V inv = Select(ok, one / Sqrt(Select(ok, len2, one)), zero);
    ox = ox * inv;
    oy = oy * inv;
    oz = oz * inv;
    if (a.outside == 0) {
      ox = Select(inside, ox, nx);
      oy = Select(inside, oy, ny);
      oz = Select(inside, oz, nz);
    }
    StoreXyz(a.out_normals, a.order_out, slot, n, contiguous, ox, oy, oz);
    if (a.outside == 2 && AnyFalse(inside)) {
      alignas(32) float lx[8], ly[8], lz[8];
      nx.Store(lx);
      ny.Store(ly);
      nz.Store(lz);
      for (std::size_t l = 0; l < n; ++l) {
        if (LaneTrue(inside, l)) continue;
        const std::size_t i = slot + l;
        float* o = a.out_normals + 3 * static_cast<std::size_t>(a.order_out ? a.order_out[i] : i);
        o[0] = lx[l];  // the input normal (in_normals may alias out_normals)
        o[1] = ly[l];
        o[2] = lz[l];
        a.outside_normal(a.context, i, o);
      }
    }
  }
}

template <int ORD, bool NORMALS>
void RunRange(const KernelArgs& a) {
  std::size_t i = a.begin;
  while (i < a.end) {
    std::size_t n = a.end - i < 8 ? a.end - i : 8;
    std::uint32_t c = 0;
    if (a.cell) {
      c = a.cell[i];
      if (a.cell[i + n - 1] != c) {
        n = 1;
        while (a.cell[i + n] == c) ++n;
      }
    }
    Group<ORD, NORMALS>(a, i, n, c);
    i += n;
  }
}

template <bool NORMALS>
void RunOrders(const KernelArgs& a) {
  const int o = a.order[0];
  if (a.order[1] == o && a.order[2] == o) {
    switch (o) {
      case 2: return RunRange<2, NORMALS>(a);
      case 3: return RunRange<3, NORMALS>(a);
      case 4: return RunRange<4, NORMALS>(a);
      case 5: return RunRange<5, NORMALS>(a);
      case 6: return RunRange<6, NORMALS>(a);
      default: break;
    }
  }
  RunRange<0, NORMALS>(a);
}

inline void RunKernel(const KernelArgs& a) {
  if (a.in_normals) RunOrders<true>(a);
  else RunOrders<false>(a);
}

// Internal: the FFD apply kernel, written once over an 8-lane vector type V that the including
// translation unit defines (ffd_kernel_avx2.cpp: __m256 with FMA; ffd_kernel_portable.cpp: float[8]).
// Include it inside an anonymous namespace after defining V, Mask, Fma, Select, Sqrt, Min, Max,
// LoadAoS8, StoreAoS8, AllTrue, AnyFalse and LaneTrue.
//
// Per run of slots sharing a cell (BindFfd sorts by cell) the cell's map is brought to power form
// once (PrepareCell, in double); per group of up to 8 slots, with r the position in the cell and
// x = 2r − 1 per axis:
//   F  = Σ_abc A_abc x^a y^b z^c   by Horner (coefficients broadcast to all lanes),
//   M  = [∂F/∂s ∂F/∂t ∂F/∂u],  J = M A⁻¹ with A = [S T U] the lattice axes,
//   n' ∝ cof(J) n = det(A)⁻¹ cof(M) Aᵀ n                    (job.h's Cofactor, Cramer's rule).
// Every lane is computed by the same instructions whatever the group it falls in, so any split of
// the slots gives the same bits.

inline void LoadLanes(const float* p, std::size_t n, float* lanes) {
  for (std::size_t l = 0; l < 8; ++l) lanes[l] = p[l < n ? l : n - 1];
}

// Loads xyz of slots [slot, slot+n) through the order table (AoS, output order, entries `stride`
// floats apart) into lanes. `contiguous`: 8 slots with consecutive outputs, packed (stride 3).
inline void LoadXyz(const float* base, std::size_t stride, const std::uint32_t* order, std::size_t slot,
                    std::size_t n, bool contiguous, V& x, V& y, V& z) {
  if (contiguous) {
    LoadAoS8(base + 3 * (order ? order[slot] : slot), x, y, z);
    return;
  }
  alignas(32) float lx[8], ly[8], lz[8];
  for (std::size_t l = 0; l < 8; ++l) {
    const std::size_t i = slot + (l < n ? l : n - 1);
    const float* p = base + stride * static_cast<std::size_t>(order ? order[i] : i);
    lx[l] = p[0];
    ly[l] = p[1];
    lz[l] = p[2];
  }
  x = V::Load(lx);
  y = V::Load(ly);
  z = V::Load(lz);
}

inline void StoreXyz(float* base, std::size_t stride, const std::uint32_t* order, std::size_t slot,
                     std::size_t n, bool contiguous, V x, V y, V z) {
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
    float* p = base + stride * static_cast<std::size_t>(order ? order[i] : i);
    p[0] = lx[l];
    p[1] = ly[l];
    p[2] = lz[l];
  }
}

// The cell's map in power form: F(x, y, z) = Σ_abc A_abc x^a y^b z^c with
//   A_abc = Σ_ijk C⁰_ia C¹_jb C²_kc P_ijk   (C^axis_qp: coefficient p of basis function q in the cell),
// contracted one axis at a time in double. A depends only on the cell and the control points, so
// every split of the slots computes the same A. Layout: A[((a·O1 + b)·O2 + c)·3 + xyz].
template <int R0, int R1, int R2>
void PrepareCell(const KernelArgs& a, std::uint32_t packed, float* A) {
  const int O0 = R0 ? R0 : a.order[0];
  const int O1 = R1 ? R1 : a.order[1];
  const int O2 = R2 ? R2 : a.order[2];
  const int ci = static_cast<int>(packed & 1023u);
  const int cj = static_cast<int>((packed >> 10) & 1023u);
  const int ck = static_cast<int>((packed >> 20) & 1023u);
  const double* C0 = a.basis[0] + ci * O0 * O0;
  const double* C1 = a.basis[1] + cj * O1 * O1;
  const double* C2 = a.basis[2] + ck * O2 * O2;
  const std::size_t si = static_cast<std::size_t>(a.stride_i), sj = static_cast<std::size_t>(a.stride_j);
  const float* P = a.control_points + 3 * (static_cast<std::size_t>(ci) * si + static_cast<std::size_t>(cj) * sj +
                                           static_cast<std::size_t>(ck));
  double T1[kMaxOrder * kMaxOrder * kMaxOrder * 3];  // [i][j][c]
  double T2[kMaxOrder * kMaxOrder * kMaxOrder * 3];  // [i][b][c]
  for (int i = 0; i < O0; ++i)
    for (int j = 0; j < O1; ++j) {
      const float* Pij = P + 3 * (static_cast<std::size_t>(i) * si + static_cast<std::size_t>(j) * sj);
      for (int c = 0; c < O2; ++c) {
        double x = 0, y = 0, z = 0;
        for (int k = 0; k < O2; ++k) {
          const double w = C2[k * O2 + c];
          x += w * Pij[3 * k];
          y += w * Pij[3 * k + 1];
          z += w * Pij[3 * k + 2];
        }
        double* t = T1 + 3 * ((i * O1 + j) * O2 + c);
        t[0] = x;
        t[1] = y;
        t[2] = z;
      }
    }
  for (int i = 0; i < O0; ++i)
    for (int b = 0; b < O1; ++b)
      for (int c = 0; c < O2; ++c) {
        double x = 0, y = 0, z = 0;
        for (int j = 0; j < O1; ++j) {
          const double w = C1[j * O1 + b];
          const double* t = T1 + 3 * ((i * O1 + j) * O2 + c);
          x += w * t[0];
          y += w * t[1];
          z += w * t[2];
        }
        double* t = T2 + 3 * ((i * O1 + b) * O2 + c);
        t[0] = x;
        t[1] = y;
        t[2] = z;
      }
  for (int aa = 0; aa < O0; ++aa)
    for (int b = 0; b < O1; ++b)
      for (int c = 0; c < O2; ++c) {
        double x = 0, y = 0, z = 0;
        for (int i = 0; i < O0; ++i) {
          const double w = C0[i * O0 + aa];
          const double* t = T2 + 3 * ((i * O1 + b) * O2 + c);
          x += w * t[0];
          y += w * t[1];
          z += w * t[2];
        }
        float* o = A + 3 * ((aa * O1 + b) * O2 + c);
        o[0] = static_cast<float>(x);
        o[1] = static_cast<float>(y);
        o[2] = static_cast<float>(z);
      }
}

template <int R0, int R1, int R2, bool NORMALS>
void Group(const KernelArgs& a, std::size_t slot, std::size_t n, std::uint32_t packed, const float* A) {
  const int O0 = R0 ? R0 : a.order[0];
  const int O1 = R1 ? R1 : a.order[1];
  const int O2 = R2 ? R2 : a.order[2];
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

  // F(x, y, z) = Σ_abc A_abc x^a y^b z^c by Horner, innermost along z (u), then y (t), then x (s);
  // with normals also ∂F/∂x, ∂F/∂y, ∂F/∂z (Horner's derivative recurrence), scaled to ∂/∂s etc.
  // The first step of each recurrence starts from zero, so it is a copy, not a multiply-add.
  V Fx = zero, Fy = zero, Fz = zero;
  V Fsx = zero, Fsy = zero, Fsz = zero, Ftx = zero, Fty = zero, Ftz = zero, Fux = zero, Fuy = zero, Fuz = zero;
  for (int i = O0 - 1; i >= 0; --i) {
    V Gx = zero, Gy = zero, Gz = zero;            // Σ_b t^b h_ib
    V Gtx = zero, Gty = zero, Gtz = zero;         // its derivative along y
    V Gux = zero, Guy = zero, Guz = zero;         // Σ_b y^b ∂h_ib/∂z
    for (int j = O1 - 1; j >= 0; --j) {
      const float* c = A + 3 * static_cast<std::size_t>((i * O1 + j) * O2);
      V hx = V::Bcast(c + 3 * (O2 - 1)), hy = V::Bcast(c + 3 * (O2 - 1) + 1), hz = V::Bcast(c + 3 * (O2 - 1) + 2);
      V dx = zero, dy = zero, dz = zero;
      for (int k = O2 - 2; k >= 0; --k) {
        if (NORMALS) {
          if (k == O2 - 2) {
            dx = hx;
            dy = hy;
            dz = hz;
          } else {
            dx = Fma(dx, xu, hx);
            dy = Fma(dy, xu, hy);
            dz = Fma(dz, xu, hz);
          }
        }
        hx = Fma(hx, xu, V::Bcast(c + 3 * k));
        hy = Fma(hy, xu, V::Bcast(c + 3 * k + 1));
        hz = Fma(hz, xu, V::Bcast(c + 3 * k + 2));
      }
      if (j == O1 - 1) {
        if (NORMALS) {  // Gt stays zero
          Gux = dx;
          Guy = dy;
          Guz = dz;
        }
        Gx = hx;
        Gy = hy;
        Gz = hz;
        continue;
      }
      if (NORMALS) {
        Gtx = Fma(Gtx, xt, Gx);
        Gty = Fma(Gty, xt, Gy);
        Gtz = Fma(Gtz, xt, Gz);
        Gux = Fma(Gux, xt, dx);
        Guy = Fma(Guy, xt, dy);
        Guz = Fma(Guz, xt, dz);
      }
      Gx = Fma(Gx, xt, hx);
      Gy = Fma(Gy, xt, hy);
      Gz = Fma(Gz, xt, hz);
    }
    if (i == O0 - 1) {
      if (NORMALS) {  // Fs stays zero
        Ftx = Gtx;
        Fty = Gty;
        Ftz = Gtz;
        Fux = Gux;
        Fuy = Guy;
        Fuz = Guz;
      }
      Fx = Gx;
      Fy = Gy;
      Fz = Gz;
      continue;
    }
    if (NORMALS) {
      Fsx = Fma(Fsx, xs, Fx);
      Fsy = Fma(Fsy, xs, Fy);
      Fsz = Fma(Fsz, xs, Fz);
      Ftx = Fma(Ftx, xs, Gtx);
      Fty = Fma(Fty, xs, Gty);
      Ftz = Fma(Ftz, xs, Gtz);
      Fux = Fma(Fux, xs, Gux);
      Fuy = Fma(Fuy, xs, Guy);
      Fuz = Fma(Fuz, xs, Guz);
    }
    Fx = Fma(Fx, xs, Gx);
    Fy = Fma(Fy, xs, Gy);
    Fz = Fma(Fz, xs, Gz);
  }
  if (NORMALS) {  // d/ds = 2·cells·d/dx; a common positive factor would not matter, these differ
    const V ks = V::Set(2.0f * static_cast<float>(a.cells[0]));
    const V kt = V::Set(2.0f * static_cast<float>(a.cells[1]));
    const V ku = V::Set(2.0f * static_cast<float>(a.cells[2]));
    Fsx = Fsx * ks;
    Fsy = Fsy * ks;
    Fsz = Fsz * ks;
    Ftx = Ftx * kt;
    Fty = Fty * kt;
    Ftz = Ftz * kt;
    Fux = Fux * ku;
    Fuy = Fuy * ku;
    Fuz = Fuz * ku;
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
  StoreXyz(a.out_positions, a.out_positions_stride, a.order_out, slot, n, contiguous && a.out_positions_stride == 3,
           Fx, Fy, Fz);

  if (NORMALS) {
    V nx, ny, nz;
    LoadXyz(a.in_normals, a.in_normals_stride, a.order_out, slot, n, contiguous && a.in_normals_stride == 3, nx, ny,
            nz);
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
    StoreXyz(a.out_normals, a.out_normals_stride, a.order_out, slot, n, contiguous && a.out_normals_stride == 3, ox,
             oy, oz);
    if (a.outside == 2 && AnyFalse(inside)) {
      alignas(32) float lx[8], ly[8], lz[8];
      nx.Store(lx);
      ny.Store(ly);
      nz.Store(lz);
      for (std::size_t l = 0; l < n; ++l) {
        if (LaneTrue(inside, l)) continue;
        const std::size_t i = slot + l;
        float* o = a.out_normals + a.out_normals_stride * static_cast<std::size_t>(a.order_out ? a.order_out[i] : i);
        o[0] = lx[l];  // the input normal (in_normals may alias out_normals)
        o[1] = ly[l];
        o[2] = lz[l];
        a.outside_normal(a.context, i, o);
      }
    }
  }
}

template <int R0, int R1, int R2, bool NORMALS>
void RunRange(const KernelArgs& a) {
  alignas(32) float A[kMaxOrder * kMaxOrder * kMaxOrder * 3];
  std::uint32_t prepared = 0xffffffffu;  // no packed cell has all bits set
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
    if (c != prepared) {
      PrepareCell<R0, R1, R2>(a, c, A);
      prepared = c;
    }
    Group<R0, R1, R2, NORMALS>(a, i, n, c, A);
    i += n;
  }
}

// Orders known at compile time for the common lattices (the loops unrolled): the same order on
// every axis, and quadratic across a limb with cubic along it (the rig's lattices, 3×3×4). Any
// other combination runs the generic loops; every slot of one lattice takes the same instance, so
// the bits do not depend on the split.
template <bool NORMALS>
void RunOrders(const KernelArgs& a) {
  const int o0 = a.order[0], o1 = a.order[1], o2 = a.order[2];
  if (o0 == o1 && o1 == o2) {
    switch (o0) {
      case 2: return RunRange<2, 2, 2, NORMALS>(a);
      case 3: return RunRange<3, 3, 3, NORMALS>(a);
      case 4: return RunRange<4, 4, 4, NORMALS>(a);
      case 5: return RunRange<5, 5, 5, NORMALS>(a);
      case 6: return RunRange<6, 6, 6, NORMALS>(a);
      default: break;
    }
  }
  if (o0 == 3 && o1 == 3 && o2 == 4) return RunRange<3, 3, 4, NORMALS>(a);
  RunRange<0, 0, 0, NORMALS>(a);
}

inline void RunKernel(const KernelArgs& a) {
  if (a.in_normals) RunOrders<true>(a);
  else RunOrders<false>(a);
}

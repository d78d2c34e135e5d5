// Internal: the projection of an int16 region of the compressed cage layout (cage_kernel.h,
// QuantRegionArgs), written once for the AVX2 and the AVX-512 builds so that both give the same
// bits, and the rows' write-out every compressed kernel shares: included by cage_kernel_avx2.cpp and cage_kernel_avx512.cpp inside their target region,
// in an anonymous namespace, after <immintrin.h>.
//
// G_q = s_q·Σ_k V̂_kq d_k, d_k = (P'_k − P_k) − (M_0 + (P_k − o)·M_1..3) (passed in, or computed
// the same way), 8 ranks to a vector, k in order with fused multiply-adds; then times s_q.

// Bytes a kernel's software prefetch runs ahead of its reads (into L1). The table's arrays are
// streamed once per frame, so what the hardware prefetchers do not bring in time costs DRAM
// latency: every line read is prefetched, once.
constexpr std::size_t kPrefetchBytes = 8192;

// The software prefetch of a linear stream: the lines of [from, to) moved kPrefetchBytes ahead,
// spread evenly over `steps` calls of Step() — the loop that reads [from, to) calls it once a
// step, so every line of what it reads next is prefetched once, at the pace it is read. (Lines
// beyond an array's end may be prefetched: a prefetch never faults.)
struct StreamPrefetch {
  // Addresses as integers: the stream runs past the arrays' ends, where no pointer may point.
  std::uintptr_t next;    // the next line to prefetch
  std::uintptr_t target;  // prefetch up to here (not a line boundary)
  std::uintptr_t end;
  std::uintptr_t per_step;
  StreamPrefetch(const void* from, const void* to, std::size_t steps) {
    const std::uintptr_t f = reinterpret_cast<std::uintptr_t>(from) + kPrefetchBytes;
    end = reinterpret_cast<std::uintptr_t>(to) + kPrefetchBytes;
    next = f & ~std::uintptr_t{63};
    target = f;
    per_step = steps ? (end - f + steps - 1) / steps : end - f;
  }
  void Step() {
    target = end - target > per_step ? target + per_step : end;
    for (; next < target; next += 64) _mm_prefetch(reinterpret_cast<const char*>(next), _MM_HINT_T0);
  }
};

// Rows [b, b + n) of a region whose sums are (sx, sy, sz)[l − b], those in [lo, hi) written:
// x_l = r_l + sum (every compressed and dense kernel: Args = RegionArgs, QuantRegionArgs or DenseArgs).
template <typename Args>
inline void WriteRows(const Args& a, std::size_t b, std::size_t n, const float* sx, const float* sy, const float* sz) {
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t l = b + i;
    if (l < a.lo || l >= a.hi) continue;
    const float* r = a.rest_points + 3 * l;
    float* o = reinterpret_cast<float*>(a.out + l * a.stride);
    o[0] = r[0] + sx[i];
    o[1] = r[1] + sy[i];
    o[2] = r[2] + sz[i];
  }
}

// Rows [b, b + lanes·N) from N vectors of each sum (V a float vector the build has: __m128,
// __m256 or __m512; row b + lanes·j + i in lane i of vector j): stored, then written by WriteRows.
template <typename Args, typename V, int N>
inline void WriteLanes(const Args& a, std::size_t b, const V (&x)[N], const V (&y)[N], const V (&z)[N]) {
  constexpr std::size_t kLanes = sizeof(V) / sizeof(float);
  alignas(64) float sx[kLanes * N], sy[kLanes * N], sz[kLanes * N];
  for (std::size_t j = 0; j < static_cast<std::size_t>(N); ++j) {
    __builtin_memcpy(sx + kLanes * j, &x[j], sizeof(V));
    __builtin_memcpy(sy + kLanes * j, &y[j], sizeof(V));
    __builtin_memcpy(sz + kLanes * j, &z[j], sizeof(V));
  }
  WriteRows(a, b, kLanes * N, sx, sy, sz);
}

// G_q ·= s_q for the region's R ranks (the projections' last step).
inline void ScaleRanks(const QuantRegionArgs& a, float* gx, float* gy, float* gz) {
  for (std::size_t q = 0; q < a.R; ++q) {
    gx[q] *= a.scales[q];
    gy[q] *= a.scales[q];
    gz[q] *= a.scales[q];
  }
}

// Dense blocks [l0, l0 + 4·NB) (cage_kernel.h, DenseArgs), one 128-bit vector of 4 rows each:
// lane i is its row's sum over k in order, a multiply then an add, as the wider vectors and the
// portable kernel sum it.
template <int NB>
void DenseBlocks128(const DenseArgs& a, std::size_t l0) {
  const std::size_t C = a.C;
  const float* w = a.w + l0 * C;  // block l0 / 4 starts at (l0 / 4)·4·C
  StreamPrefetch ahead(w, w + 4 * NB * C, C);
  __m128 x[NB], y[NB], z[NB];
  for (int j = 0; j < NB; ++j) x[j] = y[j] = z[j] = _mm_setzero_ps();
  for (std::size_t k = 0; k < C; ++k) {
    ahead.Step();
    const __m128 dx = _mm_set1_ps(a.d[3 * k]), dy = _mm_set1_ps(a.d[3 * k + 1]), dz = _mm_set1_ps(a.d[3 * k + 2]);
    for (int j = 0; j < NB; ++j) {
      const __m128 v = _mm_loadu_ps(w + static_cast<std::size_t>(j) * 4 * C + 4 * k);
      x[j] = _mm_add_ps(x[j], _mm_mul_ps(v, dx));
      y[j] = _mm_add_ps(y[j], _mm_mul_ps(v, dy));
      z[j] = _mm_add_ps(z[j], _mm_mul_ps(v, dz));
    }
  }
  WriteLanes(a, l0, x, y, z);
}

// d_k, the displacement of cage point k less the affine fit M, with separate multiplies and adds
// in cage.cpp's order (Residual): the same bits as the residual cage.cpp passes in.
inline void QuantResidual(const QuantRegionArgs& a, std::size_t k, float* d) {
  const float* m = a.moved + 3 * k;
  const float* p = a.rest + 3 * k;
  const float* M = a.affine;
  const __m128 px = _mm_sub_ss(_mm_set_ss(p[0]), _mm_set_ss(a.origin[0]));
  const __m128 py = _mm_sub_ss(_mm_set_ss(p[1]), _mm_set_ss(a.origin[1]));
  const __m128 pz = _mm_sub_ss(_mm_set_ss(p[2]), _mm_set_ss(a.origin[2]));
  for (int c = 0; c < 3; ++c) {
    __m128 fit = _mm_add_ss(_mm_set_ss(M[c]), _mm_mul_ss(px, _mm_set_ss(M[3 + c])));
    fit = _mm_add_ss(fit, _mm_mul_ss(py, _mm_set_ss(M[6 + c])));
    fit = _mm_add_ss(fit, _mm_mul_ss(pz, _mm_set_ss(M[9 + c])));
    d[c] = _mm_cvtss_f32(_mm_sub_ss(_mm_sub_ss(_mm_set_ss(m[c]), _mm_set_ss(p[c])), fit));
  }
}

template <int NC>
void QuantProjectChunks(const QuantRegionArgs& a, std::size_t R8, std::size_t q0, float* gx, float* gy, float* gz) {
  __m256 ax[NC], ay[NC], az[NC];
  for (int c = 0; c < NC; ++c) ax[c] = ay[c] = az[c] = _mm256_setzero_ps();
  StreamPrefetch ahead(a.vq, a.vq + a.C * R8, a.C);
  for (std::size_t k = 0; k < a.C; ++k) {
    float dk[3];
    const float* d = a.residual ? a.residual + 3 * k : (QuantResidual(a, k, dk), dk);
    const __m256 dx = _mm256_set1_ps(d[0]), dy = _mm256_set1_ps(d[1]), dz = _mm256_set1_ps(d[2]);
    const std::int16_t* v = a.vq + k * R8 + q0;
    ahead.Step();
    for (int c = 0; c < NC; ++c) {
      const __m256 vv = _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(v + 8 * c))));
      ax[c] = _mm256_fmadd_ps(vv, dx, ax[c]);
      ay[c] = _mm256_fmadd_ps(vv, dy, ay[c]);
      az[c] = _mm256_fmadd_ps(vv, dz, az[c]);
    }
  }
  for (int c = 0; c < NC; ++c) {
    _mm256_storeu_ps(gx + q0 + 8 * static_cast<std::size_t>(c), ax[c]);
    _mm256_storeu_ps(gy + q0 + 8 * static_cast<std::size_t>(c), ay[c]);
    _mm256_storeu_ps(gz + q0 + 8 * static_cast<std::size_t>(c), az[c]);
  }
}

// gx, gy, gz: R8 floats each; lanes from R on are left as summed (never used).
inline void QuantProject(const QuantRegionArgs& a, float* gx, float* gy, float* gz) {
  const std::size_t R8 = (a.R + 7) / 8 * 8;
  for (std::size_t q0 = 0; q0 < R8; q0 += 32) {
    switch ((R8 - q0) / 8) {
      case 1: QuantProjectChunks<1>(a, R8, q0, gx, gy, gz); break;
      case 2: QuantProjectChunks<2>(a, R8, q0, gx, gy, gz); break;
      case 3: QuantProjectChunks<3>(a, R8, q0, gx, gy, gz); break;
      default: QuantProjectChunks<4>(a, R8, q0, gx, gy, gz); break;
    }
  }
  ScaleRanks(a, gx, gy, gz);
}

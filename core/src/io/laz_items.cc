#include "laz_items.h"

#include <cstring>
#include <memory>
#include <stdexcept>

#include "byte_io.h"
#include "laz_coder.h"

namespace lprnet::io::laz {
namespace {

using detail::Get;
using detail::Put;

// ---- small helpers -------------------------------------------------------------------------

// Differences of bytes are coded modulo 256.
inline uint8_t Fold(int v) { return static_cast<uint8_t>(v < 0 ? v + 256 : v > 255 ? v - 256 : v); }
inline int Clamp8(int v) { return v <= 0 ? 0 : v >= 255 ? 255 : v; }
inline uint32_t EvenBelow(uint32_t k, uint32_t cap) { return k < cap ? (k & ~1u) : cap; }

// Median of the last five values, kept incrementally (LASzip's predictor of x/y steps).
class Median5 {
 public:
  int32_t Get() const { return v_[2]; }
  void Add(int32_t x) {
    if (high_) {
      if (x < v_[2]) {
        v_[4] = v_[3];
        v_[3] = v_[2];
        if (x < v_[0]) {
          v_[2] = v_[1];
          v_[1] = v_[0];
          v_[0] = x;
        } else if (x < v_[1]) {
          v_[2] = v_[1];
          v_[1] = x;
        } else {
          v_[2] = x;
        }
      } else {
        if (x < v_[3]) {
          v_[4] = v_[3];
          v_[3] = x;
        } else {
          v_[4] = x;
        }
        high_ = false;
      }
    } else {
      if (v_[2] < x) {
        v_[0] = v_[1];
        v_[1] = v_[2];
        if (v_[4] < x) {
          v_[2] = v_[3];
          v_[3] = v_[4];
          v_[4] = x;
        } else if (v_[3] < x) {
          v_[2] = v_[3];
          v_[3] = x;
        } else {
          v_[2] = x;
        }
      } else {
        if (v_[1] < x) {
          v_[0] = v_[1];
          v_[1] = x;
        } else {
          v_[0] = x;
        }
        high_ = true;
      }
    }
  }

 private:
  int32_t v_[5] = {0, 0, 0, 0, 0};
  bool high_ = true;
};

// Models created on first use (LASzip creates them lazily; a fresh model is the same thing).
template <std::size_t N>
class LazyModels {
 public:
  LazyModels(uint32_t symbols, bool decoder) : symbols_(symbols), decoder_(decoder) {}
  SymbolModel& operator[](std::size_t i) {
    if (!m_[i]) m_[i] = std::make_unique<SymbolModel>(symbols_, decoder_);
    return *m_[i];
  }

 private:
  std::unique_ptr<SymbolModel> m_[N];
  uint32_t symbols_;
  bool decoder_;
};

// Context tables of the format: [number of returns][return number].
constexpr uint8_t kReturnMap[8][8] = {
    {15, 14, 13, 12, 11, 10, 9, 8},  {14, 0, 1, 3, 6, 10, 10, 9},
    {13, 1, 2, 4, 7, 11, 11, 10},    {12, 3, 4, 5, 8, 12, 12, 11},
    {11, 6, 7, 8, 9, 13, 13, 12},    {10, 10, 11, 12, 13, 14, 14, 13},
    {9, 10, 11, 12, 13, 14, 15, 14}, {8, 9, 10, 11, 12, 13, 14, 15}};
constexpr uint8_t kReturnLevel[8][8] = {{0, 1, 2, 3, 4, 5, 6, 7}, {1, 0, 1, 2, 3, 4, 5, 6},
                                        {2, 1, 0, 1, 2, 3, 4, 5}, {3, 2, 1, 0, 1, 2, 3, 4},
                                        {4, 3, 2, 1, 0, 1, 2, 3}, {5, 4, 3, 2, 1, 0, 1, 2},
                                        {6, 5, 4, 3, 2, 1, 0, 1}, {7, 6, 5, 4, 3, 2, 1, 0}};
constexpr uint8_t kReturnMap6[16][16] = {{0, 1, 2, 3, 4, 5, 3, 4, 4, 5, 5, 5, 5, 5, 5, 5},
                                         {1, 0, 1, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3},
                                         {2, 1, 2, 4, 4, 4, 4, 4, 4, 4, 4, 3, 3, 3, 3, 3},
                                         {3, 3, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4},
                                         {4, 3, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4},
                                         {5, 3, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4},
                                         {3, 3, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4, 4},
                                         {4, 3, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4, 4},
                                         {4, 3, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4, 4},
                                         {5, 3, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4, 4},
                                         {5, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 4, 4, 4, 4, 4},
                                         {5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 4, 4, 4},
                                         {5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4, 4},
                                         {5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5, 4},
                                         {5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5, 5},
                                         {5, 3, 3, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 5, 5}};
constexpr uint8_t kReturnLevel8[16][16] = {{0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7, 7, 7},
                                           {1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7, 7},
                                           {2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7, 7},
                                           {3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7, 7},
                                           {4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7, 7},
                                           {5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7, 7},
                                           {6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7, 7},
                                           {7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7, 7},
                                           {7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6, 7},
                                           {7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 6},
                                           {7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5},
                                           {7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4},
                                           {7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2, 3},
                                           {7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1, 2},
                                           {7, 7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0, 1},
                                           {7, 7, 7, 7, 7, 7, 7, 7, 7, 6, 5, 4, 3, 2, 1, 0}};

[[noreturn]] void Corrupt(const std::string& why) { throw std::runtime_error(why); }

// ---- GPS time (GPSTIME11 v2 and the gps layer of POINT14 v3) ---------------------------------

// v2 codes 511 "unchanged", 512 "new sequence", 513-515 "switch"; v3 has no "unchanged" (it
// codes changed times only), so "new sequence" is 511, "switch" 512-514, 515 symbols in all.
constexpr int32_t kMulti = 500, kMultiMinus = -10;
constexpr uint32_t kMultiUnchanged = 511;

// Up to four interleaved time sequences, each predicted by its last integer step (times are
// compared as 64-bit patterns, so a step is an integer difference of doubles' bits).
class GpsCoder {
 public:
  GpsCoder(bool decoder, bool v3)
      : v3_(v3),
        full_(v3 ? 511 : 512),
        multi_(v3 ? 515 : 516, decoder),
        zero_(v3 ? 5 : 6, decoder),
        ic_(decoder, 32, 9) {}
  void Init(uint64_t t) { time_[0] = t; }

  uint64_t Read(Decoder& d) {
    for (int hops = 0; hops < 4; ++hops) {
      if (diff_[last_] == 0) {
        // v3 has no "unchanged" code here: its codes are v2's minus one.
        const uint32_t code = d.DecodeSymbol(zero_) + (v3_ ? 1 : 0);
        if (code == 1) {
          diff_[last_] = ic_.Decompress(d, 0, 0);
          time_[last_] += static_cast<uint64_t>(static_cast<int64_t>(diff_[last_]));
          extreme_[last_] = 0;
        } else if (code == 2) {
          NewSequence(d);
        } else if (code > 2) {
          last_ = (last_ + code - 2) & 3;
          continue;
        }
        return time_[last_];
      }
      const uint32_t multi = d.DecodeSymbol(multi_);
      if (multi == 1) {
        time_[last_] +=
            static_cast<uint64_t>(static_cast<int64_t>(ic_.Decompress(d, diff_[last_], 1)));
        extreme_[last_] = 0;
      } else if (multi < (v3_ ? full_ : kMultiUnchanged)) {
        int32_t step;
        if (multi == 0) {
          step = ic_.Decompress(d, 0, 7);
          Extreme(step);
        } else if (multi < static_cast<uint32_t>(kMulti)) {
          step = ic_.Decompress(d, Times(static_cast<int32_t>(multi), diff_[last_]),
                                multi < 10 ? 2 : 3);
        } else if (multi == static_cast<uint32_t>(kMulti)) {
          step = ic_.Decompress(d, Times(kMulti, diff_[last_]), 4);
          Extreme(step);
        } else {
          const int32_t m = kMulti - static_cast<int32_t>(multi);
          if (m > kMultiMinus) {
            step = ic_.Decompress(d, Times(m, diff_[last_]), 5);
          } else {
            step = ic_.Decompress(d, Times(kMultiMinus, diff_[last_]), 6);
            Extreme(step);
          }
        }
        time_[last_] += static_cast<uint64_t>(static_cast<int64_t>(step));
      } else if (multi == full_) {
        NewSequence(d);
      } else if (multi > full_) {
        last_ = (last_ + multi - full_) & 3;
        continue;
      }
      return time_[last_];
    }
    Corrupt("GPS time switches sequences in a loop");
  }

  void Write(Encoder& e, uint64_t t) {
    for (int hops = 0; hops < 2; ++hops) {
      const int64_t d64 = static_cast<int64_t>(t - time_[last_]);
      const auto d32 = static_cast<int32_t>(d64);
      const bool fits = d64 == d32;
      if (diff_[last_] == 0) {
        if (!v3_ && t == time_[last_]) {  // v3 has no "unchanged" code: a 0 step is a step
          e.EncodeSymbol(zero_, 0);
          return;
        }
        if (fits) {
          e.EncodeSymbol(zero_, Code0(1));
          ic_.Compress(e, 0, d32, 0);
          diff_[last_] = d32;
          extreme_[last_] = 0;
        } else if (const uint32_t i = OtherSequence(t)) {
          e.EncodeSymbol(zero_, Code0(i + 2));
          last_ = (last_ + i) & 3;
          continue;
        } else {
          e.EncodeSymbol(zero_, Code0(2));
          WriteNewSequence(e, t);
        }
        time_[last_] = t;
        return;
      }
      if (!v3_ && t == time_[last_]) {
        e.EncodeSymbol(multi_, kMultiUnchanged);
        return;
      }
      if (!fits) {
        if (const uint32_t i = OtherSequence(t)) {
          e.EncodeSymbol(multi_, full_ + i);
          last_ = (last_ + i) & 3;
          continue;
        }
        e.EncodeSymbol(multi_, full_);
        WriteNewSequence(e, t);
        time_[last_] = t;
        return;
      }
      // The step as a multiple of the last step; huge ratios saturate (any code decodes).
      const float ratio = static_cast<float>(d32) / static_cast<float>(diff_[last_]);
      const int32_t multi = ratio >= 1e9f    ? kMulti
                            : ratio <= -1e9f ? kMultiMinus
                            : ratio >= 0     ? static_cast<int32_t>(ratio + 0.5)
                                             : static_cast<int32_t>(ratio - 0.5);
      if (multi == 1) {
        e.EncodeSymbol(multi_, 1);
        ic_.Compress(e, diff_[last_], d32, 1);
        extreme_[last_] = 0;
      } else if (multi > 0 && multi < kMulti) {
        e.EncodeSymbol(multi_, static_cast<uint32_t>(multi));
        ic_.Compress(e, Times(multi, diff_[last_]), d32, multi < 10 ? 2 : 3);
      } else if (multi >= kMulti) {
        e.EncodeSymbol(multi_, kMulti);
        ic_.Compress(e, Times(kMulti, diff_[last_]), d32, 4);
        Extreme(d32);
      } else if (multi < 0 && multi > kMultiMinus) {
        e.EncodeSymbol(multi_, static_cast<uint32_t>(kMulti - multi));
        ic_.Compress(e, Times(multi, diff_[last_]), d32, 5);
      } else if (multi < 0) {
        e.EncodeSymbol(multi_, static_cast<uint32_t>(kMulti - kMultiMinus));
        ic_.Compress(e, Times(kMultiMinus, diff_[last_]), d32, 6);
        Extreme(d32);
      } else {
        e.EncodeSymbol(multi_, 0);
        ic_.Compress(e, 0, d32, 7);
        Extreme(d32);
      }
      time_[last_] = t;
      return;
    }
  }

 private:
  static int32_t Times(int32_t m, int32_t d) {
    return static_cast<int32_t>(static_cast<uint32_t>(m) * static_cast<uint32_t>(d));
  }
  uint32_t Code0(uint32_t v2_code) const { return v3_ ? v2_code - 1 : v2_code; }
  // Steps far from the prediction become the new prediction after four in a row.
  void Extreme(int32_t step) {
    if (++extreme_[last_] > 3) {
      diff_[last_] = step;
      extreme_[last_] = 0;
    }
  }
  uint32_t OtherSequence(uint64_t t) const {
    for (uint32_t i = 1; i < 4; ++i) {
      const int64_t d = static_cast<int64_t>(t - time_[(last_ + i) & 3]);
      if (d == static_cast<int32_t>(d)) return i;
    }
    return 0;
  }
  void NewSequence(Decoder& d) {
    next_ = (next_ + 1) & 3;
    const auto high =
        static_cast<uint32_t>(ic_.Decompress(d, static_cast<int32_t>(time_[last_] >> 32), 8));
    time_[next_] = (static_cast<uint64_t>(high) << 32) | d.ReadInt();
    last_ = next_;
    diff_[last_] = 0;
    extreme_[last_] = 0;
  }
  void WriteNewSequence(Encoder& e, uint64_t t) {
    ic_.Compress(e, static_cast<int32_t>(time_[last_] >> 32), static_cast<int32_t>(t >> 32), 8);
    e.WriteInt(static_cast<uint32_t>(t));
    next_ = (next_ + 1) & 3;
    last_ = next_;
    diff_[last_] = 0;
    extreme_[last_] = 0;
  }

  bool v3_;
  uint32_t full_;  // the "new sequence" code
  SymbolModel multi_, zero_;
  IntegerCoder ic_;
  uint32_t last_ = 0, next_ = 0;
  uint64_t time_[4] = {0, 0, 0, 0};
  int32_t diff_[4] = {0, 0, 0, 0};
  int32_t extreme_[4] = {0, 0, 0, 0};
};

// ---- RGB and NIR (RGB12 v2, RGB14 / RGBNIR14 v3) -------------------------------------------

// Byte-wise deltas; green and blue are predicted from red's change.
class RgbCoder {
 public:
  explicit RgbCoder(bool decoder) : used_(128, decoder) {
    for (int i = 0; i < 6; ++i) diff_.emplace_back(256, decoder);
  }

  // `last` is the colour the prediction starts from; it receives the new one.
  void Read(Decoder& d, uint8_t* item, uint16_t* last_) {
    uint16_t v[3];
    const uint32_t sym = d.DecodeSymbol(used_);
    v[0] = (sym & 1) ? Fold(d.DecodeSymbol(diff_[0]) + (last_[0] & 255)) : (last_[0] & 0xFF);
    v[0] |= (sym & 2) ? Fold(d.DecodeSymbol(diff_[1]) + (last_[0] >> 8)) << 8 : (last_[0] & 0xFF00);
    if (sym & 64) {
      int diff = (v[0] & 0xFF) - (last_[0] & 0xFF);
      v[1] = (sym & 4) ? Fold(d.DecodeSymbol(diff_[2]) + Clamp8(diff + (last_[1] & 255)))
                       : (last_[1] & 0xFF);
      if (sym & 16) {
        const uint32_t corr = d.DecodeSymbol(diff_[4]);
        diff = (diff + ((v[1] & 0xFF) - (last_[1] & 0xFF))) / 2;
        v[2] = Fold(corr + Clamp8(diff + (last_[2] & 255)));
      } else {
        v[2] = last_[2] & 0xFF;
      }
      diff = (v[0] >> 8) - (last_[0] >> 8);
      v[1] |= (sym & 8) ? Fold(d.DecodeSymbol(diff_[3]) + Clamp8(diff + (last_[1] >> 8))) << 8
                        : (last_[1] & 0xFF00);
      if (sym & 32) {
        const uint32_t corr = d.DecodeSymbol(diff_[5]);
        diff = (diff + ((v[1] >> 8) - (last_[1] >> 8))) / 2;
        v[2] |= Fold(corr + Clamp8(diff + (last_[2] >> 8))) << 8;
      } else {
        v[2] |= last_[2] & 0xFF00;
      }
    } else {
      v[1] = v[2] = v[0];
    }
    std::memcpy(last_, v, 6);
    std::memcpy(item, v, 6);
  }

  // Returns whether the colour differs from the last one.
  bool Write(Encoder& e, const uint8_t* item, uint16_t* last_) {
    uint16_t v[3];
    std::memcpy(v, item, 6);
    auto lo = [](uint16_t x) { return x & 0xFF; };
    auto hi = [](uint16_t x) { return x >> 8; };
    uint32_t sym = (lo(last_[0]) != lo(v[0])) | ((hi(last_[0]) != hi(v[0])) << 1) |
                   ((lo(last_[1]) != lo(v[1])) << 2) | ((hi(last_[1]) != hi(v[1])) << 3) |
                   ((lo(last_[2]) != lo(v[2])) << 4) | ((hi(last_[2]) != hi(v[2])) << 5);
    const bool grey = lo(v[0]) == lo(v[1]) && lo(v[0]) == lo(v[2]) && hi(v[0]) == hi(v[1]) &&
                      hi(v[0]) == hi(v[2]);
    if (!grey) sym |= 64;
    e.EncodeSymbol(used_, sym);
    int diff_l = 0, diff_h = 0;
    if (sym & 1) {
      diff_l = lo(v[0]) - lo(last_[0]);
      e.EncodeSymbol(diff_[0], Fold(diff_l));
    }
    if (sym & 2) {
      diff_h = hi(v[0]) - hi(last_[0]);
      e.EncodeSymbol(diff_[1], Fold(diff_h));
    }
    if (sym & 64) {
      if (sym & 4) e.EncodeSymbol(diff_[2], Fold(lo(v[1]) - Clamp8(diff_l + lo(last_[1]))));
      if (sym & 16) {
        diff_l = (diff_l + lo(v[1]) - lo(last_[1])) / 2;
        e.EncodeSymbol(diff_[4], Fold(lo(v[2]) - Clamp8(diff_l + lo(last_[2]))));
      }
      if (sym & 8) e.EncodeSymbol(diff_[3], Fold(hi(v[1]) - Clamp8(diff_h + hi(last_[1]))));
      if (sym & 32) {
        diff_h = (diff_h + hi(v[1]) - hi(last_[1])) / 2;
        e.EncodeSymbol(diff_[5], Fold(hi(v[2]) - Clamp8(diff_h + hi(last_[2]))));
      }
    }
    std::memcpy(last_, v, 6);
    return (sym & 63) != 0;
  }

 private:
  SymbolModel used_;
  std::vector<SymbolModel> diff_;
};

class NirCoder {
 public:
  explicit NirCoder(bool decoder) : used_(4, decoder), lo_(256, decoder), hi_(256, decoder) {}
  void Read(Decoder& d, uint8_t* item, uint16_t& last) {
    const uint32_t sym = d.DecodeSymbol(used_);
    uint16_t v = (sym & 1) ? Fold(d.DecodeSymbol(lo_) + (last & 255)) : (last & 0xFF);
    v |= (sym & 2) ? Fold(d.DecodeSymbol(hi_) + (last >> 8)) << 8 : (last & 0xFF00);
    last = v;
    Put<uint16_t>(item, v);
  }
  bool Write(Encoder& e, const uint8_t* item, uint16_t& last) {
    const uint16_t v = Get<uint16_t>(item);
    const uint32_t sym = ((last & 0xFF) != (v & 0xFF)) | (((last >> 8) != (v >> 8)) << 1);
    e.EncodeSymbol(used_, sym);
    if (sym & 1) e.EncodeSymbol(lo_, Fold((v & 0xFF) - (last & 0xFF)));
    if (sym & 2) e.EncodeSymbol(hi_, Fold((v >> 8) - (last >> 8)));
    last = v;
    return sym != 0;
  }

 private:
  SymbolModel used_, lo_, hi_;
};

// WAVEPACKET13 v1 / WAVEPACKET14 v3 (29 bytes: descriptor index, then offset, size, return
// point and x/y/z of LAS 1.3's wave packet record). The offset is predicted as "same as the
// last", "right after the last packet" or a 32-bit step; the floats are coded as their bits.
// The state a context owns (models, last offset step) is here; the last record it predicts
// from is passed in, because LASzip 3 predicts across contexts on a switch (see LastsFor).
class WaveCoder {
 public:
  static constexpr std::size_t kSize = 29;
  explicit WaveCoder(bool decoder)
      : index_(256, decoder),
        ic_offset_(decoder, 32),
        ic_size_(decoder, 32),
        ic_return_(decoder, 32),
        ic_xyz_(decoder, 32, 3) {
    for (int i = 0; i < 4; ++i) offset_.emplace_back(4, decoder);
  }
  void Read(Decoder& d, uint8_t* item, uint8_t* last) {
    item[0] = static_cast<uint8_t>(d.DecodeSymbol(index_));
    const uint64_t last_offset = Get<uint64_t>(last + 1);
    const uint32_t last_size = Get<uint32_t>(last + 9);
    sym_ = d.DecodeSymbol(offset_[sym_]);
    uint64_t offset = last_offset;
    if (sym_ == 1) {
      offset = last_offset + last_size;
    } else if (sym_ == 2) {
      diff_ = ic_offset_.Decompress(d, diff_);
      offset = last_offset + static_cast<uint64_t>(static_cast<int64_t>(diff_));
    } else if (sym_ == 3) {
      const uint64_t low = d.ReadInt();
      offset = (static_cast<uint64_t>(d.ReadInt()) << 32) | low;
    }
    Put<uint64_t>(item + 1, offset);
    Put<int32_t>(item + 9, ic_size_.Decompress(d, Get<int32_t>(last + 9)));
    Put<int32_t>(item + 13, ic_return_.Decompress(d, Get<int32_t>(last + 13)));
    for (uint32_t c = 0; c < 3; ++c) {
      Put<int32_t>(item + 17 + 4 * c, ic_xyz_.Decompress(d, Get<int32_t>(last + 17 + 4 * c), c));
    }
    std::memcpy(last, item, kSize);
  }
  // Returns whether the item differs from last.
  bool Write(Encoder& e, const uint8_t* item, uint8_t* last) {
    const bool changed = std::memcmp(item, last, kSize) != 0;
    e.EncodeSymbol(index_, item[0]);
    const auto step64 = static_cast<int64_t>(Get<uint64_t>(item + 1) - Get<uint64_t>(last + 1));
    const auto step32 = static_cast<int32_t>(step64);
    uint32_t sym = 3;
    if (step64 == step32) sym = step32 == 0 ? 0 : step32 == Get<int32_t>(last + 9) ? 1 : 2;
    e.EncodeSymbol(offset_[sym_], sym);
    sym_ = sym;
    if (sym == 2) {
      ic_offset_.Compress(e, diff_, step32);
      diff_ = step32;
    } else if (sym == 3) {
      const uint64_t offset = Get<uint64_t>(item + 1);
      e.WriteInt(static_cast<uint32_t>(offset));
      e.WriteInt(static_cast<uint32_t>(offset >> 32));
    }
    ic_size_.Compress(e, Get<int32_t>(last + 9), Get<int32_t>(item + 9));
    ic_return_.Compress(e, Get<int32_t>(last + 13), Get<int32_t>(item + 13));
    for (uint32_t c = 0; c < 3; ++c) {
      ic_xyz_.Compress(e, Get<int32_t>(last + 17 + 4 * c), Get<int32_t>(item + 17 + 4 * c), c);
    }
    std::memcpy(last, item, kSize);
    return changed;
  }

 private:
  SymbolModel index_;
  std::vector<SymbolModel> offset_;  // by the last offset symbol
  uint32_t sym_ = 0;
  int32_t diff_ = 0;
  IntegerCoder ic_offset_, ic_size_, ic_return_, ic_xyz_;
};

// ---- point-wise version 2 ----------------------------------------------------------------

// POINT10: x/y as steps predicted by the median of the last five steps of the same return
// kind, z from the last z of the same return level; attributes only when they change.
class Point10Coder {
 public:
  explicit Point10Coder(bool decoder)
      : changed_(64, decoder),
        ic_intensity_(decoder, 16, 4),
        scan_rank_{{256, decoder}, {256, decoder}},
        ic_psid_(decoder, 16),
        bit_byte_(256, decoder),
        classification_(256, decoder),
        user_data_(256, decoder),
        ic_dx_(decoder, 32, 2),
        ic_dy_(decoder, 32, 22),
        ic_z_(decoder, 32, 20) {}

  void Init(const uint8_t* item) {
    std::memcpy(last_, item, 20);
    last_[12] = last_[13] = 0;  // the format predicts the first intensity from zero
  }

  void Read(Decoder& d, uint8_t* item) {
    const uint32_t changed = d.DecodeSymbol(changed_);
    if (changed & 32) last_[14] = static_cast<uint8_t>(d.DecodeSymbol(bit_byte_[last_[14]]));
    const uint32_t r = last_[14] & 7, n = (last_[14] >> 3) & 7;
    const uint32_t m = kReturnMap[n][r], l = kReturnLevel[n][r];
    if (changed) {
      if (changed & 16) {
        last_intensity_[m] =
            static_cast<uint16_t>(ic_intensity_.Decompress(d, last_intensity_[m], m < 3 ? m : 3));
      }
      Put<uint16_t>(last_ + 12, last_intensity_[m]);
      if (changed & 8) {
        last_[15] = static_cast<uint8_t>(d.DecodeSymbol(classification_[last_[15]]));
      }
      if (changed & 4) {
        const uint32_t v = d.DecodeSymbol(scan_rank_[(last_[14] >> 6) & 1]);
        last_[16] = Fold(static_cast<int>(v) + last_[16]);
      }
      if (changed & 2) last_[17] = static_cast<uint8_t>(d.DecodeSymbol(user_data_[last_[17]]));
      if (changed & 1) {
        Put<uint16_t>(last_ + 18,
                      static_cast<uint16_t>(ic_psid_.Decompress(d, Get<uint16_t>(last_ + 18))));
      }
    }
    int32_t diff = ic_dx_.Decompress(d, dx_[m].Get(), n == 1);
    Put<uint32_t>(last_, Get<uint32_t>(last_) + static_cast<uint32_t>(diff));
    dx_[m].Add(diff);
    diff = ic_dy_.Decompress(d, dy_[m].Get(), (n == 1) + EvenBelow(ic_dx_.k(), 20));
    Put<uint32_t>(last_ + 4, Get<uint32_t>(last_ + 4) + static_cast<uint32_t>(diff));
    dy_[m].Add(diff);
    const uint32_t kz = (ic_dx_.k() + ic_dy_.k()) / 2;
    last_height_[l] = ic_z_.Decompress(d, last_height_[l], (n == 1) + EvenBelow(kz, 18));
    Put<int32_t>(last_ + 8, last_height_[l]);
    std::memcpy(item, last_, 20);
  }

  void Write(Encoder& e, const uint8_t* item) {
    const uint32_t r = item[14] & 7, n = (item[14] >> 3) & 7;
    const uint32_t m = kReturnMap[n][r], l = kReturnLevel[n][r];
    const uint16_t intensity = Get<uint16_t>(item + 12);
    const uint16_t psid = Get<uint16_t>(item + 18), last_psid = Get<uint16_t>(last_ + 18);
    const uint32_t changed = ((last_[14] != item[14]) << 5) |
                             ((last_intensity_[m] != intensity) << 4) |
                             ((last_[15] != item[15]) << 3) | ((last_[16] != item[16]) << 2) |
                             ((last_[17] != item[17]) << 1) | (last_psid != psid);
    e.EncodeSymbol(changed_, changed);
    if (changed & 32) e.EncodeSymbol(bit_byte_[last_[14]], item[14]);
    if (changed & 16) {
      ic_intensity_.Compress(e, last_intensity_[m], intensity, m < 3 ? m : 3);
      last_intensity_[m] = intensity;
    }
    if (changed & 8) e.EncodeSymbol(classification_[last_[15]], item[15]);
    if (changed & 4) {
      e.EncodeSymbol(scan_rank_[(item[14] >> 6) & 1], Fold(item[16] - last_[16]));
    }
    if (changed & 2) e.EncodeSymbol(user_data_[last_[17]], item[17]);
    if (changed & 1) ic_psid_.Compress(e, last_psid, psid);
    int32_t diff = static_cast<int32_t>(Get<uint32_t>(item) - Get<uint32_t>(last_));
    ic_dx_.Compress(e, dx_[m].Get(), diff, n == 1);
    dx_[m].Add(diff);
    diff = static_cast<int32_t>(Get<uint32_t>(item + 4) - Get<uint32_t>(last_ + 4));
    ic_dy_.Compress(e, dy_[m].Get(), diff, (n == 1) + EvenBelow(ic_dx_.k(), 20));
    dy_[m].Add(diff);
    const uint32_t kz = (ic_dx_.k() + ic_dy_.k()) / 2;
    const int32_t z = Get<int32_t>(item + 8);
    ic_z_.Compress(e, last_height_[l], z, (n == 1) + EvenBelow(kz, 18));
    last_height_[l] = z;
    std::memcpy(last_, item, 20);
  }

 private:
  SymbolModel changed_;
  IntegerCoder ic_intensity_;
  SymbolModel scan_rank_[2];
  IntegerCoder ic_psid_;
  LazyModels<256> bit_byte_, classification_, user_data_;
  IntegerCoder ic_dx_, ic_dy_, ic_z_;
  uint8_t last_[20] = {};
  uint16_t last_intensity_[16] = {};
  Median5 dx_[16], dy_[16];
  int32_t last_height_[8] = {};
};

class BytesCoder {
 public:
  BytesCoder(bool decoder, std::size_t n) : last_(n, 0) {
    for (std::size_t i = 0; i < n; ++i) m_.emplace_back(256, decoder);
  }
  void Init(const uint8_t* item) { std::memcpy(last_.data(), item, last_.size()); }
  void Read(Decoder& d, uint8_t* item) {
    for (std::size_t i = 0; i < last_.size(); ++i) {
      last_[i] = Fold(last_[i] + static_cast<int>(d.DecodeSymbol(m_[i])));
    }
    std::memcpy(item, last_.data(), last_.size());
  }
  void Write(Encoder& e, const uint8_t* item) {
    for (std::size_t i = 0; i < last_.size(); ++i) e.EncodeSymbol(m_[i], Fold(item[i] - last_[i]));
    std::memcpy(last_.data(), item, last_.size());
  }

 private:
  std::vector<SymbolModel> m_;
  std::vector<uint8_t> last_;
};

// The record layout of a point-wise item list: point10 [gps] [rgb] [bytes].
struct PointwiseLayout {
  int gps = -1, rgb = -1, wave = -1, bytes = -1;
  std::size_t nbytes = 0;
};

PointwiseLayout PointwiseOf(const std::vector<Item>& items) {
  PointwiseLayout p;
  int at = 0;
  for (const Item& it : items) {
    if (it.type == kGpsTime11) p.gps = at;
    if (it.type == kRgb12) p.rgb = at;
    if (it.type == kWavePacket13) p.wave = at;
    if (it.type == kByte) {
      p.bytes = at;
      p.nbytes = it.size;
    }
    at += it.size;
  }
  return p;
}

struct PointwiseCoder {
  PointwiseCoder(bool decoder, const PointwiseLayout& l)
      : layout(l),
        point(decoder),
        gps(decoder, false),
        rgb(decoder),
        wave(decoder),
        bytes(decoder, l.nbytes) {}
  void Init(const uint8_t* r) {
    point.Init(r);
    if (layout.gps >= 0) gps.Init(Get<uint64_t>(r + layout.gps));
    if (layout.rgb >= 0) std::memcpy(rgb_last, r + layout.rgb, 6);
    if (layout.wave >= 0) std::memcpy(wave_last, r + layout.wave, WaveCoder::kSize);
    if (layout.bytes >= 0) bytes.Init(r + layout.bytes);
  }
  PointwiseLayout layout;
  Point10Coder point;
  GpsCoder gps;
  RgbCoder rgb;
  uint16_t rgb_last[3] = {0, 0, 0};
  WaveCoder wave;
  uint8_t wave_last[WaveCoder::kSize] = {};
  BytesCoder bytes;
};

void DecodePointwise(const std::vector<Item>& items, const uint8_t* data, std::size_t size,
                     std::size_t n, uint8_t* out, std::size_t rl) {
  if (size < rl) Corrupt("chunk of " + std::to_string(size) + " bytes is shorter than a record");
  std::memcpy(out, data, rl);
  if (n == 1) return;
  auto c = std::make_unique<PointwiseCoder>(true, PointwiseOf(items));
  c->Init(out);
  Decoder d;
  d.Init(data + rl, size - rl);
  const PointwiseLayout& l = c->layout;
  for (std::size_t i = 1; i < n; ++i) {
    uint8_t* r = out + i * rl;
    c->point.Read(d, r);
    if (l.gps >= 0) Put<uint64_t>(r + l.gps, c->gps.Read(d));
    if (l.rgb >= 0) c->rgb.Read(d, r + l.rgb, c->rgb_last);
    if (l.wave >= 0) c->wave.Read(d, r + l.wave, c->wave_last);
    if (l.bytes >= 0) c->bytes.Read(d, r + l.bytes);
  }
}

void EncodePointwise(const std::vector<Item>& items, const uint8_t* records, std::size_t n,
                     std::size_t rl, std::vector<uint8_t>& out) {
  out.insert(out.end(), records, records + rl);
  auto c = std::make_unique<PointwiseCoder>(false, PointwiseOf(items));
  c->Init(records);
  Encoder e;
  const PointwiseLayout& l = c->layout;
  for (std::size_t i = 1; i < n; ++i) {
    const uint8_t* r = records + i * rl;
    c->point.Write(e, r);
    if (l.gps >= 0) c->gps.Write(e, Get<uint64_t>(r + l.gps));
    if (l.rgb >= 0) c->rgb.Write(e, r + l.rgb, c->rgb_last);
    if (l.wave >= 0) c->wave.Write(e, r + l.wave, c->wave_last);
    if (l.bytes >= 0) c->bytes.Write(e, r + l.bytes);
  }
  e.Done();
  out.insert(out.end(), e.bytes().begin(), e.bytes().end());
}

// ---- layered version 3 -------------------------------------------------------------------

// A POINT14 record's fields as the compressor models them.
struct P14 {
  int32_t x = 0, y = 0, z = 0;
  uint16_t intensity = 0;
  uint8_t r = 0, n = 0, class_flags = 0, channel = 0, scan_dir = 0, edge = 0, cls = 0, user = 0;
  int16_t angle = 0;
  uint16_t psid = 0;
  uint64_t gps = 0;
  bool gps_change = false;
  uint32_t Flags() const { return (edge << 5) | (scan_dir << 4) | class_flags; }
};

P14 Unpack14(const uint8_t* p) {
  P14 q;
  q.x = Get<int32_t>(p);
  q.y = Get<int32_t>(p + 4);
  q.z = Get<int32_t>(p + 8);
  q.intensity = Get<uint16_t>(p + 12);
  q.r = p[14] & 15;
  q.n = p[14] >> 4;
  q.class_flags = p[15] & 15;
  q.channel = (p[15] >> 4) & 3;
  q.scan_dir = (p[15] >> 6) & 1;
  q.edge = p[15] >> 7;
  q.cls = p[16];
  q.user = p[17];
  q.angle = Get<int16_t>(p + 18);
  q.psid = Get<uint16_t>(p + 20);
  q.gps = Get<uint64_t>(p + 22);
  return q;
}

void Pack14(const P14& q, uint8_t* p) {
  Put<int32_t>(p, q.x);
  Put<int32_t>(p + 4, q.y);
  Put<int32_t>(p + 8, q.z);
  Put<uint16_t>(p + 12, q.intensity);
  p[14] = static_cast<uint8_t>(q.r | (q.n << 4));
  p[15] =
      static_cast<uint8_t>(q.class_flags | (q.channel << 4) | (q.scan_dir << 6) | (q.edge << 7));
  p[16] = q.cls;
  p[17] = q.user;
  Put<int16_t>(p + 18, q.angle);
  Put<uint16_t>(p + 20, q.psid);
  Put<uint64_t>(p + 22, q.gps);
}

// The models of one scanner channel; a channel's first point starts it from the last point of
// the channel before it.
struct Channel14 {
  Channel14(bool d, const P14& from)
      : channel(3, d),
        returns(16, d),
        return_number(16, d),
        return_gps_same(13, d),
        ic_dx(d, 32, 2),
        ic_dy(d, 32, 22),
        ic_z(d, 32, 20),
        classification(256, d),
        flags(64, d),
        user_data(256, d),
        ic_intensity(d, 16, 4),
        ic_angle(d, 16, 2),
        ic_psid(d, 16),
        gps(d, true) {
    for (int i = 0; i < 8; ++i) changed.emplace_back(128, d);
    last = from;
    last.gps_change = false;
    for (int i = 0; i < 8; ++i) {
      last_z[i] = from.z;
      last_intensity[i] = from.intensity;
    }
    gps.Init(from.gps);
  }
  P14 last;
  std::vector<SymbolModel> changed;
  SymbolModel channel;
  LazyModels<16> returns, return_number;
  SymbolModel return_gps_same;
  IntegerCoder ic_dx, ic_dy, ic_z;
  LazyModels<64> classification, flags, user_data;
  IntegerCoder ic_intensity, ic_angle, ic_psid;
  GpsCoder gps;
  Median5 dx[12], dy[12];
  int32_t last_z[8];
  uint16_t last_intensity[8];
};

enum Layer14 { kXY, kZ, kClass, kFlags, kIntensity, kAngle, kUser, kPsid, kGps, kLayers14 };

// What an item after POINT14 (RGB, NIR, extra bytes) keeps per scanner channel: its models
// and the values it predicts from.
struct Extra14 {
  Extra14(bool d, std::size_t nbytes) : rgb(d), nir(d), wave(d), last_bytes(nbytes, 0) {
    for (std::size_t i = 0; i < nbytes; ++i) bytes.emplace_back(256, d);
  }
  RgbCoder rgb;
  uint16_t last_rgb[3] = {0, 0, 0};
  NirCoder nir;
  uint16_t last_nir = 0;
  WaveCoder wave;
  uint8_t last_wave[WaveCoder::kSize] = {};
  std::vector<SymbolModel> bytes;  // one model (and one layer) per byte
  std::vector<uint8_t> last_bytes;
};

// Everything after POINT14 in a layered item list.
struct Extras14 {
  int rgb = -1, nir = -1, wave = -1, bytes = -1;  // offsets in the record
  std::size_t nbytes = 0;
  // Layers in item order: rgb, nir, wave packet, one per extra byte.
  std::size_t rgb_layer() const { return kLayers14; }
  std::size_t nir_layer() const { return rgb_layer() + (rgb >= 0 ? 1 : 0); }
  std::size_t wave_layer() const { return nir_layer() + (nir >= 0 ? 1 : 0); }
  std::size_t byte_layer() const { return wave_layer() + (wave >= 0 ? 1 : 0); }
  std::size_t layers() const { return byte_layer() - kLayers14 + (bytes >= 0 ? nbytes : 0); }
};

Extras14 ExtrasOf(const std::vector<Item>& items) {
  Extras14 x;
  int at = 0;
  for (const Item& it : items) {
    if (it.type == kRgb14) x.rgb = at;
    if (it.type == kRgbNir14) {
      x.rgb = at;
      x.nir = at + 6;
    }
    if (it.type == kWavePacket14) x.wave = at;
    if (it.type == kByte14) {
      x.bytes = at;
      x.nbytes = it.size;
    }
    at += it.size;
  }
  return x;
}

struct LayeredState {
  LayeredState(bool d, const Extras14& x) : decoder(d), extras(x) {}
  bool decoder;
  Extras14 extras;
  std::unique_ptr<Channel14> ch[4];
  uint32_t cur = 0;
  std::unique_ptr<Extra14> extra[4];
  uint32_t extra_cur = 0;  // the channel the extras last used

  void Start(const uint8_t* r) {
    const P14 p = Unpack14(r);
    cur = extra_cur = p.channel;
    ch[cur] = std::make_unique<Channel14>(decoder, p);
    extra[cur] = std::make_unique<Extra14>(decoder, extras.nbytes);
    CopyExtras(r, *extra[cur]);
  }
  void CopyExtras(const uint8_t* r, Extra14& to) const {
    if (extras.rgb >= 0) std::memcpy(to.last_rgb, r + extras.rgb, 6);
    if (extras.nir >= 0) to.last_nir = Get<uint16_t>(r + extras.nir);
    if (extras.wave >= 0) std::memcpy(to.last_wave, r + extras.wave, WaveCoder::kSize);
    if (extras.bytes >= 0) std::memcpy(to.last_bytes.data(), r + extras.bytes, extras.nbytes);
  }
  // The channel the extras use for a point: LASzip 3 hands them POINT14's channel only on the
  // points where it changes and channel 0 on all others. A channel seen for the first time
  // starts from the previous one's values; on a switch to a known channel this one point is
  // predicted from (and updates) the previous channel's values. Odd, but it is the format.
  Extra14& LastsFor(uint32_t ctx) {
    const uint32_t prev = extra_cur;
    if (ctx == prev) return *extra[ctx];
    extra_cur = ctx;
    if (extra[ctx]) return *extra[prev];
    extra[ctx] = std::make_unique<Extra14>(decoder, extras.nbytes);
    Extra14& from = *extra[prev];
    Extra14& to = *extra[ctx];
    std::memcpy(to.last_rgb, from.last_rgb, 6);
    to.last_nir = from.last_nir;
    std::memcpy(to.last_wave, from.last_wave, WaveCoder::kSize);
    to.last_bytes = from.last_bytes;
    return to;
  }
};

void DecodeLayered(const std::vector<Item>& items, const uint8_t* data, std::size_t size,
                   std::size_t n, uint8_t* out, std::size_t rl) {
  if (size < rl + 4) Corrupt("chunk of " + std::to_string(size) + " bytes is too short");
  std::memcpy(out, data, rl);
  LayeredState s(true, ExtrasOf(items));
  s.Start(out);
  std::size_t at = rl;
  const uint32_t count = Get<uint32_t>(data + at);
  at += 4;
  if (count != n) {
    Corrupt("chunk says it holds " + std::to_string(count) + " points, the chunk table " +
            std::to_string(n));
  }
  const Extras14& x = s.extras;
  const std::size_t layers = kLayers14 + x.layers();
  if (size - at < 4 * layers) Corrupt("chunk ends inside its layer sizes");
  std::vector<uint32_t> sizes(layers);
  for (std::size_t i = 0; i < layers; ++i) sizes[i] = Get<uint32_t>(data + at + 4 * i);
  at += 4 * layers;
  std::vector<Decoder> dec(layers);
  std::vector<bool> has(layers, false);
  for (std::size_t i = 0; i < layers; ++i) {
    if (sizes[i] > size - at) {
      Corrupt("layer " + std::to_string(i) + " of " + std::to_string(sizes[i]) +
              " bytes runs past the end of the chunk");
    }
    if (sizes[i]) {
      if (n > 1) dec[i].Init(data + at, sizes[i]);
      has[i] = true;
    }
    at += sizes[i];
  }
  if (n > 1 && !has[kXY]) Corrupt("chunk has no coordinate layer");
  const std::size_t rgb_layer = x.rgb_layer(), nir_layer = x.nir_layer();
  const std::size_t wave_layer = x.wave_layer(), byte_layer = x.byte_layer();

  for (std::size_t i = 1; i < n; ++i) {
    uint8_t* rec = out + i * rl;
    Decoder& dxy = dec[kXY];
    Channel14* c = s.ch[s.cur].get();
    bool switched = false;
    {
      const P14& l0 = c->last;
      const uint32_t lpr = (l0.r == 1 ? 1 : 0) + (l0.r >= l0.n ? 2 : 0) + (l0.gps_change ? 4 : 0);
      const uint32_t cv = dxy.DecodeSymbol(c->changed[lpr]);
      if (cv & 64) {
        switched = true;
        const uint32_t next = (s.cur + dxy.DecodeSymbol(c->channel) + 1) % 4;
        if (!s.ch[next]) s.ch[next] = std::make_unique<Channel14>(true, c->last);
        s.cur = next;
        c = s.ch[next].get();
        c->last.channel = static_cast<uint8_t>(next);
      }
      P14& last = c->last;
      const bool psid_change = cv & 32, gps_change = cv & 16, angle_change = cv & 8;
      const uint32_t last_n = last.n, last_r = last.r;
      const uint32_t nn = (cv & 4) ? dxy.DecodeSymbol(c->returns[last_n]) : last_n;
      last.n = static_cast<uint8_t>(nn);
      uint32_t r = last_r;
      switch (cv & 3) {
        case 1:
          r = (last_r + 1) % 16;
          break;
        case 2:
          r = (last_r + 15) % 16;
          break;
        case 3:
          r = gps_change ? dxy.DecodeSymbol(c->return_number[last_r])
                         : (last_r + dxy.DecodeSymbol(c->return_gps_same) + 2) % 16;
          break;
        default:
          break;
      }
      last.r = static_cast<uint8_t>(r);
      const uint32_t m = kReturnMap6[nn][r], l = kReturnLevel8[nn][r];
      const uint32_t cpr = (r == 1 ? 2 : 0) + (r >= nn ? 1 : 0);
      const uint32_t md = (m << 1) | gps_change;
      int32_t diff = c->ic_dx.Decompress(dxy, c->dx[md].Get(), nn == 1);
      last.x = static_cast<int32_t>(static_cast<uint32_t>(last.x) + static_cast<uint32_t>(diff));
      c->dx[md].Add(diff);
      diff = c->ic_dy.Decompress(dxy, c->dy[md].Get(), (nn == 1) + EvenBelow(c->ic_dx.k(), 20));
      last.y = static_cast<int32_t>(static_cast<uint32_t>(last.y) + static_cast<uint32_t>(diff));
      c->dy[md].Add(diff);
      if (has[kZ]) {
        const uint32_t kz = (c->ic_dx.k() + c->ic_dy.k()) / 2;
        last.z = c->ic_z.Decompress(dec[kZ], c->last_z[l], (nn == 1) + EvenBelow(kz, 18));
        c->last_z[l] = last.z;
      }
      if (has[kClass]) {
        const uint32_t ccc = ((last.cls & 0x1F) << 1) + (cpr == 3 ? 1 : 0);
        last.cls = static_cast<uint8_t>(dec[kClass].DecodeSymbol(c->classification[ccc]));
      }
      if (has[kFlags]) {
        const uint32_t f = dec[kFlags].DecodeSymbol(c->flags[last.Flags()]);
        last.edge = (f >> 5) & 1;
        last.scan_dir = (f >> 4) & 1;
        last.class_flags = f & 15;
      }
      if (has[kIntensity]) {
        uint16_t& li = c->last_intensity[(cpr << 1) | gps_change];
        li = static_cast<uint16_t>(c->ic_intensity.Decompress(dec[kIntensity], li, cpr));
        last.intensity = li;
      }
      if (has[kAngle] && angle_change) {
        last.angle =
            static_cast<int16_t>(c->ic_angle.Decompress(dec[kAngle], last.angle, gps_change));
      }
      if (has[kUser]) {
        last.user = static_cast<uint8_t>(dec[kUser].DecodeSymbol(c->user_data[last.user / 4]));
      }
      if (has[kPsid] && psid_change) {
        last.psid = static_cast<uint16_t>(c->ic_psid.Decompress(dec[kPsid], last.psid));
      }
      if (has[kGps] && gps_change) last.gps = c->gps.Read(dec[kGps]);
      Pack14(last, rec);
      last.gps_change = gps_change;
    }
    if (!x.layers()) continue;
    const uint32_t ctx = switched ? s.cur : 0;
    Extra14& lasts = s.LastsFor(ctx);
    Extra14& models = *s.extra[ctx];
    if (x.rgb >= 0) {
      if (has[rgb_layer]) {
        models.rgb.Read(dec[rgb_layer], rec + x.rgb, lasts.last_rgb);
      } else {
        std::memcpy(rec + x.rgb, lasts.last_rgb, 6);
      }
    }
    if (x.nir >= 0) {
      if (has[nir_layer]) {
        models.nir.Read(dec[nir_layer], rec + x.nir, lasts.last_nir);
      } else {
        Put<uint16_t>(rec + x.nir, lasts.last_nir);
      }
    }
    if (x.wave >= 0) {
      if (has[wave_layer]) {
        models.wave.Read(dec[wave_layer], rec + x.wave, lasts.last_wave);
      } else {
        std::memcpy(rec + x.wave, lasts.last_wave, WaveCoder::kSize);
      }
    }
    for (std::size_t b = 0; b < x.nbytes; ++b) {
      uint8_t& last = lasts.last_bytes[b];
      if (has[byte_layer + b]) {
        last = Fold(last + static_cast<int>(dec[byte_layer + b].DecodeSymbol(models.bytes[b])));
      }
      rec[x.bytes + b] = last;
    }
  }
}

void EncodeLayered(const std::vector<Item>& items, const uint8_t* records, std::size_t n,
                   std::size_t rl, std::vector<uint8_t>& out) {
  out.insert(out.end(), records, records + rl);
  LayeredState s(false, ExtrasOf(items));
  s.Start(records);
  const Extras14& x = s.extras;
  const std::size_t layers = kLayers14 + x.layers();
  std::vector<Encoder> enc(layers);
  std::vector<bool> changed(layers, false);
  changed[kXY] = changed[kZ] = true;  // always written
  const std::size_t rgb_layer = x.rgb_layer(), nir_layer = x.nir_layer();
  const std::size_t wave_layer = x.wave_layer(), byte_layer = x.byte_layer();

  for (std::size_t i = 1; i < n; ++i) {
    const uint8_t* rec = records + i * rl;
    const P14 p = Unpack14(rec);
    Encoder& exy = enc[kXY];
    Channel14* c = s.ch[s.cur].get();
    const P14& l0 = c->last;
    const uint32_t lpr = (l0.r == 1 ? 1 : 0) + (l0.r >= l0.n ? 2 : 0) + (l0.gps_change ? 4 : 0);
    const uint32_t next = p.channel;
    const P14& ref = (next != s.cur && s.ch[next]) ? s.ch[next]->last : c->last;
    const bool psid_change = p.psid != ref.psid, gps_change = p.gps != ref.gps;
    const bool angle_change = p.angle != ref.angle;
    const uint32_t last_n = ref.n, last_r = ref.r, nn = p.n, r = p.r;
    uint32_t cv = ((next != s.cur) << 6) | (psid_change << 5) | (gps_change << 4) |
                  (angle_change << 3) | ((nn != last_n) << 2);
    if (r != last_r) cv |= r == (last_r + 1) % 16 ? 1 : r == (last_r + 15) % 16 ? 2 : 3;
    exy.EncodeSymbol(c->changed[lpr], cv);
    if (cv & 64) {
      const int diff = static_cast<int>(next) - static_cast<int>(s.cur);
      exy.EncodeSymbol(c->channel, static_cast<uint32_t>(diff > 0 ? diff - 1 : diff + 3));
      if (!s.ch[next]) s.ch[next] = std::make_unique<Channel14>(false, c->last);
      s.cur = next;
      c = s.ch[next].get();
    }
    const P14 last = c->last;
    if (cv & 4) exy.EncodeSymbol(c->returns[last_n], nn);
    if ((cv & 3) == 3) {
      if (gps_change) {
        exy.EncodeSymbol(c->return_number[last_r], r);
      } else {
        const int diff = static_cast<int>(r) - static_cast<int>(last_r);
        exy.EncodeSymbol(c->return_gps_same,
                         static_cast<uint32_t>(diff > 1 ? diff - 2 : diff + 14));
      }
    }
    const uint32_t m = kReturnMap6[nn][r], l = kReturnLevel8[nn][r];
    const uint32_t cpr = (r == 1 ? 2 : 0) + (r >= nn ? 1 : 0);
    const uint32_t md = (m << 1) | gps_change;
    int32_t diff = static_cast<int32_t>(static_cast<uint32_t>(p.x) - static_cast<uint32_t>(last.x));
    c->ic_dx.Compress(exy, c->dx[md].Get(), diff, nn == 1);
    c->dx[md].Add(diff);
    diff = static_cast<int32_t>(static_cast<uint32_t>(p.y) - static_cast<uint32_t>(last.y));
    c->ic_dy.Compress(exy, c->dy[md].Get(), diff, (nn == 1) + EvenBelow(c->ic_dx.k(), 20));
    c->dy[md].Add(diff);
    const uint32_t kz = (c->ic_dx.k() + c->ic_dy.k()) / 2;
    c->ic_z.Compress(enc[kZ], c->last_z[l], p.z, (nn == 1) + EvenBelow(kz, 18));
    c->last_z[l] = p.z;
    if (p.cls != last.cls) changed[kClass] = true;
    enc[kClass].EncodeSymbol(c->classification[((last.cls & 0x1F) << 1) + (cpr == 3 ? 1 : 0)],
                             p.cls);
    if (p.Flags() != last.Flags()) changed[kFlags] = true;
    enc[kFlags].EncodeSymbol(c->flags[last.Flags()], p.Flags());
    if (p.intensity != last.intensity) changed[kIntensity] = true;
    uint16_t& li = c->last_intensity[(cpr << 1) | gps_change];
    c->ic_intensity.Compress(enc[kIntensity], li, p.intensity, cpr);
    li = p.intensity;
    if (angle_change) {
      changed[kAngle] = true;
      c->ic_angle.Compress(enc[kAngle], last.angle, p.angle, gps_change);
    }
    if (p.user != last.user) changed[kUser] = true;
    enc[kUser].EncodeSymbol(c->user_data[last.user / 4], p.user);
    if (psid_change) {
      changed[kPsid] = true;
      c->ic_psid.Compress(enc[kPsid], last.psid, p.psid);
    }
    if (gps_change) {
      changed[kGps] = true;
      c->gps.Write(enc[kGps], p.gps);
    }
    c->last = p;
    c->last.gps_change = gps_change;

    if (!x.layers()) continue;
    const uint32_t ctx = (cv & 64) ? s.cur : 0;
    Extra14& lasts = s.LastsFor(ctx);
    Extra14& models = *s.extra[ctx];
    if (x.rgb >= 0 && models.rgb.Write(enc[rgb_layer], rec + x.rgb, lasts.last_rgb)) {
      changed[rgb_layer] = true;
    }
    if (x.nir >= 0 && models.nir.Write(enc[nir_layer], rec + x.nir, lasts.last_nir)) {
      changed[nir_layer] = true;
    }
    if (x.wave >= 0 && models.wave.Write(enc[wave_layer], rec + x.wave, lasts.last_wave)) {
      changed[wave_layer] = true;
    }
    for (std::size_t b = 0; b < x.nbytes; ++b) {
      uint8_t& prev = lasts.last_bytes[b];
      const uint8_t v = rec[x.bytes + b];
      enc[byte_layer + b].EncodeSymbol(models.bytes[b], Fold(v - prev));
      if (v != prev) changed[byte_layer + b] = true;
      prev = v;
    }
  }
  const auto count = static_cast<uint32_t>(n);
  uint8_t word[4];
  Put<uint32_t>(word, count);
  out.insert(out.end(), word, word + 4);
  for (std::size_t i = 0; i < layers; ++i) {
    if (changed[i]) enc[i].Done();
    Put<uint32_t>(word, changed[i] ? static_cast<uint32_t>(enc[i].bytes().size()) : 0u);
    out.insert(out.end(), word, word + 4);
  }
  for (std::size_t i = 0; i < layers; ++i) {
    if (changed[i]) out.insert(out.end(), enc[i].bytes().begin(), enc[i].bytes().end());
  }
}

}  // namespace

std::vector<Item> ItemsFor(int pf, std::size_t extra) {
  std::vector<Item> items;
  const auto x = static_cast<uint16_t>(extra);
  if (pf <= 5) {
    items.push_back({kPoint10, 20, 2});
    if (pf == 1 || pf >= 3) items.push_back({kGpsTime11, 8, 2});
    if (pf == 2 || pf == 3 || pf == 5) items.push_back({kRgb12, 6, 2});
    if (pf == 4 || pf == 5) items.push_back({kWavePacket13, 29, 1});
    if (extra) items.push_back({kByte, x, 2});
  } else {
    items.push_back({kPoint14, 30, 3});
    if (pf == 7) items.push_back({kRgb14, 6, 3});
    if (pf == 8 || pf == 10) items.push_back({kRgbNir14, 8, 3});
    if (pf == 9 || pf == 10) items.push_back({kWavePacket14, 29, 3});
    if (extra) items.push_back({kByte14, x, 3});
  }
  return items;
}

bool Layered(const std::vector<Item>& items) { return !items.empty() && items[0].type == kPoint14; }

std::string WhyUnsupported(const std::vector<Item>& items) {
  if (items.empty()) return "the LASzip record lists no items";
  // The only orders LASzip writes: a point item first, then its companions in record order.
  const bool layered = Layered(items);
  if (!layered && items[0].type != kPoint10) {
    return "the LASzip item list does not start with a point item (type " +
           std::to_string(items[0].type) + ")";
  }
  int last_rank = 0;
  for (std::size_t i = 0; i < items.size(); ++i) {
    const Item& it = items[i];
    const std::string name =
        "item type " + std::to_string(it.type) + " version " + std::to_string(it.version);
    int rank = 0;
    std::size_t size = 0;
    uint16_t version = layered ? 3 : 2;
    switch (it.type) {
      case kPoint10:
        rank = 1, size = 20;
        break;
      case kGpsTime11:
        rank = 2, size = 8;
        break;
      case kRgb12:
        rank = 3, size = 6;
        break;
      case kWavePacket13:
        rank = 4, size = 29, version = 1;  // LASzip has no later version of this item
        break;
      case kByte:
        rank = 5, size = it.size;
        break;
      case kPoint14:
        rank = 1, size = 30;
        break;
      case kRgb14:
        rank = 3, size = 6;
        break;
      case kRgbNir14:
        rank = 3, size = 8;
        break;
      case kWavePacket14:
        rank = 4, size = 29;
        break;
      case kByte14:
        rank = 5, size = it.size;
        break;
      default:
        return "unknown LASzip " + name;
    }
    const bool family_ok = layered ? (it.type >= kPoint14) : (it.type <= kWavePacket13);
    if (!family_ok || rank <= last_rank || (i > 0 && rank == 1)) {
      return "LASzip item list mixes or reorders items (" + name + ")";
    }
    last_rank = rank;
    if (it.size != size || size == 0) {
      return "LASzip " + name + " has size " + std::to_string(it.size);
    }
    if (it.version != version) {
      return "LASzip " + name + " is not supported (lprnet reads " +
             (layered ? "layered version 3" : "point-wise version 2") +
             " compressors; the legacy version 1 and the experimental version 4 are not)";
    }
  }
  return "";
}

void DecodeChunk(const std::vector<Item>& items, const uint8_t* data, std::size_t size,
                 std::size_t n, uint8_t* out, std::size_t rl) {
  if (n == 0) return;
  try {
    if (Layered(items)) {
      DecodeLayered(items, data, size, n, out, rl);
    } else {
      DecodePointwise(items, data, size, n, out, rl);
    }
  } catch (const Overrun&) {
    Corrupt("the compressed data ends before its " + std::to_string(n) + " points");
  }
}

void EncodeChunk(const std::vector<Item>& items, const uint8_t* records, std::size_t n,
                 std::size_t rl, std::vector<uint8_t>& out) {
  if (Layered(items)) {
    EncodeLayered(items, records, n, rl, out);
  } else {
    EncodePointwise(items, records, n, rl, out);
  }
}

}  // namespace lprnet::io::laz

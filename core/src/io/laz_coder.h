// The entropy coder of LASzip (internal): a 32-bit range coder with adaptive symbol and bit
// models and the integer compressor built on them. Written here from the LASzip format
// description; every rounding and update rule below is part of the format, so a change breaks
// compatibility with every LAZ file.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace lprnet::io::laz {

inline constexpr uint32_t kMinLength = 0x01000000u;
inline constexpr uint32_t kMaxLength = 0xFFFFFFFFu;
inline constexpr int kBitShift = 13;  // bit model probabilities have 13 bits
inline constexpr uint32_t kBitMaxCount = 1u << kBitShift;
inline constexpr int kSymbolShift = 15;  // symbol model distributions have 15 bits
inline constexpr uint32_t kSymbolMaxCount = 1u << kSymbolShift;

/// Thrown when a decoder runs past the bytes it was given (a corrupt or truncated chunk).
struct Overrun {};

/// Adaptive model of one binary decision.
struct BitModel {
  uint32_t bit_0_count = 1, bit_count = 2, bit_0_prob = 1u << (kBitShift - 1);
  uint32_t update_cycle = 4, bits_until_update = 4;
  void Update();
};

/// Adaptive model of a symbol in [0, symbols); decoders also keep a lookup table.
class SymbolModel {
 public:
  SymbolModel(uint32_t symbols, bool decoder);
  void Update();

  uint32_t symbols, last_symbol;
  uint32_t table_shift = 0, table_size = 0;
  uint32_t total_count = 0, update_cycle, symbols_until_update;
  std::vector<uint32_t> distribution, count, table;
  bool decoder;
};

/// Reads symbols from one arithmetic-coded byte range.
class Decoder {
 public:
  /// Starts decoding data[0, size); reads the 4 leading bytes.
  void Init(const uint8_t* data, std::size_t size);

  uint32_t DecodeBit(BitModel& m) {
    const uint32_t x = m.bit_0_prob * (length_ >> kBitShift);
    const uint32_t sym = value_ >= x;
    if (!sym) {
      length_ = x;
      ++m.bit_0_count;
    } else {
      value_ -= x;
      length_ -= x;
    }
    if (length_ < kMinLength) Renorm();
    if (--m.bits_until_update == 0) m.Update();
    return sym;
  }

  uint32_t DecodeSymbol(SymbolModel& m) {
    uint32_t sym, x, y = length_;
    if (!m.table.empty()) {
      length_ >>= kSymbolShift;
      const uint32_t dv = value_ / length_;
      // A valid stream keeps dv below 2^15; the clamp keeps a corrupt one inside the table.
      const uint32_t t = std::min(dv >> m.table_shift, m.table_size);
      sym = m.table[t];
      uint32_t n = m.table[t + 1] + 1;
      while (n > sym + 1) {  // bisection inside the table's bracket
        const uint32_t k = (sym + n) >> 1;
        if (m.distribution[k] > dv) {
          n = k;
        } else {
          sym = k;
        }
      }
      x = m.distribution[sym] * length_;
      if (sym != m.last_symbol) y = m.distribution[sym + 1] * length_;
    } else {
      x = sym = 0;
      length_ >>= kSymbolShift;
      uint32_t n = m.symbols, k = n >> 1;
      do {
        const uint32_t z = length_ * m.distribution[k];
        if (z > value_) {
          n = k;
          y = z;
        } else {
          sym = k;
          x = z;
        }
      } while ((k = (sym + n) >> 1) != sym);
    }
    value_ -= x;
    length_ = y - x;
    if (length_ < kMinLength) Renorm();
    ++m.count[sym];
    if (--m.symbols_until_update == 0) m.Update();
    return sym;
  }

  uint32_t ReadBits(uint32_t bits) {
    if (bits > 19) {
      const uint32_t low = ReadShort();
      return (ReadBits(bits - 16) << 16) | low;
    }
    length_ >>= bits;
    const uint32_t sym = value_ / length_;
    value_ -= length_ * sym;
    if (length_ < kMinLength) Renorm();
    return sym;
  }
  uint32_t ReadShort() {
    length_ >>= 16;
    const uint32_t sym = value_ / length_;
    value_ -= length_ * sym;
    if (length_ < kMinLength) Renorm();
    return sym;
  }
  uint32_t ReadInt() {
    const uint32_t low = ReadShort();
    return (ReadShort() << 16) | low;
  }

 private:
  uint8_t NextByte() {
    if (pos_ == end_) throw Overrun{};
    return *pos_++;
  }
  void Renorm() {
    do {
      value_ = (value_ << 8) | NextByte();
    } while ((length_ <<= 8) < kMinLength);
  }

  const uint8_t* pos_ = nullptr;
  const uint8_t* end_ = nullptr;
  uint32_t value_ = 0, length_ = kMaxLength;
};

/// Writes symbols into a growing byte buffer.
class Encoder {
 public:
  void EncodeBit(BitModel& m, uint32_t sym) {
    const uint32_t x = m.bit_0_prob * (length_ >> kBitShift);
    if (!sym) {
      length_ = x;
      ++m.bit_0_count;
    } else {
      const uint32_t before = base_;
      base_ += x;
      length_ -= x;
      if (before > base_) Carry();
    }
    if (length_ < kMinLength) Renorm();
    if (--m.bits_until_update == 0) m.Update();
  }

  void EncodeSymbol(SymbolModel& m, uint32_t sym) {
    const uint32_t before = base_;
    if (sym == m.last_symbol) {  // the top of the interval needs no product
      const uint32_t x = m.distribution[sym] * (length_ >> kSymbolShift);
      base_ += x;
      length_ -= x;
    } else {
      length_ >>= kSymbolShift;
      const uint32_t x = m.distribution[sym] * length_;
      base_ += x;
      length_ = m.distribution[sym + 1] * length_ - x;
    }
    if (before > base_) Carry();
    if (length_ < kMinLength) Renorm();
    ++m.count[sym];
    if (--m.symbols_until_update == 0) m.Update();
  }

  void WriteBits(uint32_t bits, uint32_t sym) {
    if (bits > 19) {
      WriteShort(sym & 0xFFFF);
      sym >>= 16;
      bits -= 16;
    }
    const uint32_t before = base_;
    length_ >>= bits;
    base_ += sym * length_;
    if (before > base_) Carry();
    if (length_ < kMinLength) Renorm();
  }
  void WriteShort(uint32_t sym) {
    const uint32_t before = base_;
    length_ >>= 16;
    base_ += sym * length_;
    if (before > base_) Carry();
    if (length_ < kMinLength) Renorm();
  }
  void WriteInt(uint32_t sym) {
    WriteShort(sym & 0xFFFF);
    WriteShort(sym >> 16);
  }

  /// Flushes the final bytes (and the padding the decoder reads ahead); the coder is reset.
  void Done();
  std::vector<uint8_t>& bytes() { return out_; }

 private:
  void Carry() {
    std::size_t i = out_.size();
    while (i > 0 && out_[i - 1] == 0xFF) out_[--i] = 0;
    if (i > 0) ++out_[i - 1];
  }
  void Renorm() {
    do {
      out_.push_back(static_cast<uint8_t>(base_ >> 24));
      base_ <<= 8;
    } while ((length_ <<= 8) < kMinLength);
  }

  std::vector<uint8_t> out_;
  uint32_t base_ = 0, length_ = kMaxLength;
};

/// Codes integers as a corrector to a prediction, in one of several contexts: the corrector's
/// bit length k is a symbol, its value within 2^k a symbol (high bits) plus raw low bits.
class IntegerCoder {
 public:
  IntegerCoder(bool decoder, uint32_t bits = 16, uint32_t contexts = 1, uint32_t bits_high = 8,
               uint32_t range = 0);
  int32_t Decompress(Decoder& d, int32_t pred, uint32_t context = 0);
  void Compress(Encoder& e, int32_t pred, int32_t real, uint32_t context = 0);
  /// Bit length of the last corrector (LASzip's getK(), used as a context by the callers).
  uint32_t k() const { return k_; }

 private:
  uint32_t k_ = 0, bits_high_;
  uint32_t corr_bits_, corr_range_;
  int32_t corr_min_, corr_max_;
  std::vector<SymbolModel> bits_;
  BitModel corr0_;
  std::vector<SymbolModel> corr_;  // index k-1 for k = 1..corr_bits
};

}  // namespace lprnet::io::laz

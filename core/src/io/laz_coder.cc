#include "laz_coder.h"

namespace lprnet::io::laz {

void BitModel::Update() {
  if ((bit_count += update_cycle) > kBitMaxCount) {  // halve the counts past the threshold
    bit_count = (bit_count + 1) >> 1;
    bit_0_count = (bit_0_count + 1) >> 1;
    if (bit_0_count == bit_count) ++bit_count;
  }
  const uint32_t scale = 0x80000000u / bit_count;
  bit_0_prob = (bit_0_count * scale) >> (31 - kBitShift);
  update_cycle = (5 * update_cycle) >> 2;
  if (update_cycle > 64) update_cycle = 64;
  bits_until_update = update_cycle;
}

SymbolModel::SymbolModel(uint32_t n, bool is_decoder)
    : symbols(n), last_symbol(n - 1), update_cycle(n), decoder(is_decoder) {
  // Large alphabets get a lookup table for decoding (it does not change what is decoded).
  if (decoder && symbols > 16) {
    uint32_t table_bits = 3;
    while (symbols > (1u << (table_bits + 2))) ++table_bits;
    table_size = 1u << table_bits;
    table_shift = kSymbolShift - table_bits;
    table.assign(table_size + 2, 0);
  }
  distribution.assign(symbols, 0);
  count.assign(symbols, 1);
  Update();
  symbols_until_update = update_cycle = (symbols + 6) >> 1;
}

void SymbolModel::Update() {
  if ((total_count += update_cycle) > kSymbolMaxCount) {
    total_count = 0;
    for (uint32_t n = 0; n < symbols; ++n) total_count += (count[n] = (count[n] + 1) >> 1);
  }
  uint32_t sum = 0, s = 0;
  const uint32_t scale = 0x80000000u / total_count;
  if (table.empty()) {
    for (uint32_t k = 0; k < symbols; ++k) {
      distribution[k] = (scale * sum) >> (31 - kSymbolShift);
      sum += count[k];
    }
  } else {
    for (uint32_t k = 0; k < symbols; ++k) {
      distribution[k] = (scale * sum) >> (31 - kSymbolShift);
      sum += count[k];
      const uint32_t w = distribution[k] >> table_shift;
      while (s < w) table[++s] = k - 1;
    }
    table[0] = 0;
    while (s <= table_size) table[++s] = symbols - 1;
  }
  update_cycle = (5 * update_cycle) >> 2;
  const uint32_t max_cycle = (symbols + 6) << 3;
  if (update_cycle > max_cycle) update_cycle = max_cycle;
  symbols_until_update = update_cycle;
}

void Decoder::Init(const uint8_t* data, std::size_t size) {
  pos_ = data;
  end_ = data + size;
  length_ = kMaxLength;
  value_ = 0;
  for (int i = 0; i < 4; ++i) value_ = (value_ << 8) | NextByte();
}

void Encoder::Done() {
  const uint32_t before = base_;
  bool another_byte = true;
  if (length_ > 2 * kMinLength) {
    base_ += kMinLength;
    length_ = kMinLength >> 1;
  } else {
    base_ += kMinLength >> 1;
    length_ = kMinLength >> 9;
    another_byte = false;
  }
  if (before > base_) Carry();
  Renorm();
  // The decoder reads four bytes ahead: pad so that it never reads past the end.
  out_.push_back(0);
  out_.push_back(0);
  if (another_byte) out_.push_back(0);
  base_ = 0;
  length_ = kMaxLength;
}

IntegerCoder::IntegerCoder(bool decoder, uint32_t bits, uint32_t contexts, uint32_t bits_high,
                           uint32_t range)
    : bits_high_(bits_high) {
  if (range) {
    corr_bits_ = 0;
    corr_range_ = range;
    for (uint32_t r = range; r; r >>= 1) ++corr_bits_;
    if (corr_range_ == (1u << (corr_bits_ - 1))) --corr_bits_;
    corr_min_ = -static_cast<int32_t>(corr_range_ / 2);
    corr_max_ = static_cast<int32_t>(corr_min_ + corr_range_ - 1);
  } else if (bits && bits < 32) {
    corr_bits_ = bits;
    corr_range_ = 1u << bits;
    corr_min_ = -static_cast<int32_t>(corr_range_ / 2);
    corr_max_ = static_cast<int32_t>(corr_min_ + corr_range_ - 1);
  } else {
    corr_bits_ = 32;
    corr_range_ = 0;
    corr_min_ = INT32_MIN;
    corr_max_ = INT32_MAX;
  }
  bits_.reserve(contexts);
  for (uint32_t i = 0; i < contexts; ++i) bits_.emplace_back(corr_bits_ + 1, decoder);
  corr_.reserve(corr_bits_);
  for (uint32_t i = 1; i <= corr_bits_; ++i) {
    corr_.emplace_back(i <= bits_high_ ? 1u << i : 1u << bits_high_, decoder);
  }
}

int32_t IntegerCoder::Decompress(Decoder& d, int32_t pred, uint32_t context) {
  k_ = d.DecodeSymbol(bits_[context]);
  int32_t c;
  if (k_ == 0) {
    c = static_cast<int32_t>(d.DecodeBit(corr0_));
  } else if (k_ < 32) {
    uint32_t u;
    if (k_ <= bits_high_) {
      u = d.DecodeSymbol(corr_[k_ - 1]);
    } else {
      const uint32_t k1 = k_ - bits_high_;
      u = d.DecodeSymbol(corr_[k_ - 1]);
      u = (u << k1) | d.ReadBits(k1);
    }
    // u lies in [0, 2^k): the upper half are the positive correctors, the lower the negative.
    if (u >= (1u << (k_ - 1))) {
      c = static_cast<int32_t>(u + 1);
    } else {
      c = static_cast<int32_t>(u - ((1u << k_) - 1));
    }
  } else {
    c = corr_min_;
  }
  uint32_t real = static_cast<uint32_t>(pred) + static_cast<uint32_t>(c);
  if (static_cast<int32_t>(real) < 0) {
    real += corr_range_;
  } else if (real >= corr_range_) {
    real -= corr_range_;
  }
  return static_cast<int32_t>(real);
}

void IntegerCoder::Compress(Encoder& e, int32_t pred, int32_t real, uint32_t context) {
  int32_t c = static_cast<int32_t>(static_cast<uint32_t>(real) - static_cast<uint32_t>(pred));
  if (c < corr_min_) {
    c = static_cast<int32_t>(static_cast<uint32_t>(c) + corr_range_);
  } else if (c > corr_max_) {
    c = static_cast<int32_t>(static_cast<uint32_t>(c) - corr_range_);
  }
  uint32_t c1 = c <= 0 ? 0u - static_cast<uint32_t>(c) : static_cast<uint32_t>(c) - 1;
  k_ = 0;
  while (c1) {
    c1 >>= 1;
    ++k_;
  }
  e.EncodeSymbol(bits_[context], k_);
  if (k_ == 0) {
    e.EncodeBit(corr0_, static_cast<uint32_t>(c));
  } else if (k_ < 32) {
    uint32_t u = c < 0 ? static_cast<uint32_t>(c) + ((1u << k_) - 1) : static_cast<uint32_t>(c) - 1;
    if (k_ <= bits_high_) {
      e.EncodeSymbol(corr_[k_ - 1], u);
    } else {
      const uint32_t k1 = k_ - bits_high_;
      e.EncodeSymbol(corr_[k_ - 1], u >> k1);
      e.WriteBits(k1, u & ((1u << k1) - 1));
    }
  }
}

}  // namespace lprnet::io::laz

#include <pfem/checkpoint.h>
#include <pfem/parameters.h>

#include <cstdint>
#include <cstdio>
#include <fstream>

namespace PFEM
{
  namespace
  {
    constexpr std::uint32_t checkpoint_version = 2;
    const std::string       checkpoint_magic   = "pfem-checkpoint";

    template <typename T>
    void
    write_value(std::ostream &out, const T &value)
    {
      out.write(reinterpret_cast<const char *>(&value), sizeof(T));
    }

    template <typename T>
    void
    read_value(std::istream &in, T &value)
    {
      in.read(reinterpret_cast<char *>(&value), sizeof(T));
    }

    template <typename T>
    void
    write_vector(std::ostream &out, const std::vector<T> &values)
    {
      write_value(out, static_cast<std::uint64_t>(values.size()));
      out.write(reinterpret_cast<const char *>(values.data()), values.size() * sizeof(T));
    }

    template <typename T>
    void
    read_vector(std::istream &in, std::vector<T> &values)
    {
      std::uint64_t size = 0;
      read_value(in, size);
      if (!in || size > (1ull << 32))
        throw InputError("corrupt checkpoint");
      values.resize(size);
      in.read(reinterpret_cast<char *>(values.data()), size * sizeof(T));
    }

    void
    write_string(std::ostream &out, const std::string &text)
    {
      write_vector(out, std::vector<char>(text.begin(), text.end()));
    }

    std::string
    read_string(std::istream &in)
    {
      std::vector<char> text;
      read_vector(in, text);
      return std::string(text.begin(), text.end());
    }
  } // namespace



  template <int dim>
  void
  save_checkpoint(const std::string        &filename,
                  const RunState           &state,
                  const ParticleCloud<dim> &particles)
  {
    const std::string temporary = filename + ".tmp";
    {
      std::ofstream out(temporary, std::ios::binary);
      if (!out)
        throw InputError("Output/Directory: cannot write '" + filename + "'");
      write_string(out, checkpoint_magic);
      write_value(out, checkpoint_version);
      write_value(out, static_cast<std::uint32_t>(dim));

      write_value(out, state.time);
      write_value(out, state.step);
      write_value(out, state.step_cuts);
      write_value(out, state.total_picard);
      write_value(out, state.inserted);
      write_value(out, state.removed);
      write_value(out, state.initial_area);
      write_value(out, state.last_time_step);
      write_value(out, state.time_series_bytes);
      write_value(out, static_cast<std::uint64_t>(state.vtu_records.size()));
      for (const auto &[t, name] : state.vtu_records)
        {
          write_value(out, t);
          write_string(out, name);
        }

      write_vector(out, particles.position);
      write_vector(out, particles.velocity);
      write_vector(out, particles.pressure);
      write_vector(out, particles.accumulated_strain);
      write_vector(out, particles.initial_position);
      write_vector(out, particles.kind);
      write_vector(out, particles.id);
      write_value(out, particles.next_id);
      if (!out)
        throw InputError("Output/Directory: cannot write '" + filename + "'");
    }
    std::rename(temporary.c_str(), filename.c_str());
  }



  template <int dim>
  void
  load_checkpoint(const std::string  &filename,
                  RunState           &state,
                  ParticleCloud<dim> &particles)
  {
    std::ifstream in(filename, std::ios::binary);
    if (!in)
      throw InputError("--restart: no checkpoint '" + filename +
                       "' (set Output/Checkpoint interval > 0 in the first run)");
    std::uint32_t version = 0, file_dim = 0;
    const bool    magic_ok = read_string(in) == checkpoint_magic;
    read_value(in, version);
    read_value(in, file_dim);
    if (!magic_ok || version != checkpoint_version || file_dim != dim)
      throw InputError("--restart: '" + filename +
                       "' is not a checkpoint of this program version");

    read_value(in, state.time);
    read_value(in, state.step);
    read_value(in, state.step_cuts);
    read_value(in, state.total_picard);
    read_value(in, state.inserted);
    read_value(in, state.removed);
    read_value(in, state.initial_area);
    read_value(in, state.last_time_step);
    read_value(in, state.time_series_bytes);
    std::uint64_t n_records = 0;
    read_value(in, n_records);
    state.vtu_records.clear();
    for (std::uint64_t r = 0; in && r < n_records; ++r)
      {
        double t = 0.;
        read_value(in, t);
        state.vtu_records.emplace_back(t, read_string(in));
      }

    read_vector(in, particles.position);
    read_vector(in, particles.velocity);
    read_vector(in, particles.pressure);
    read_vector(in, particles.accumulated_strain);
    read_vector(in, particles.initial_position);
    read_vector(in, particles.kind);
    read_vector(in, particles.id);
    read_value(in, particles.next_id);
    if (!in)
      throw InputError("--restart: '" + filename + "' is truncated");
  }



  template void
  save_checkpoint(const std::string &, const RunState &, const ParticleCloud<2> &);
  template void
  load_checkpoint(const std::string &, RunState &, ParticleCloud<2> &);
} // namespace PFEM

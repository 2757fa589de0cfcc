#include <pfem/checkpoint.h>
#include <pfem/csv_writer.h>
#include <pfem/parameters.h>

#include <cstdint>
#include <cstdio>
#include <fstream>

namespace PFEM
{
  namespace
  {
    constexpr std::uint32_t checkpoint_version = 9;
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

    /// Writes each field given to it.
    struct Writer
    {
      std::ostream &out;

      template <typename T>
      void
      operator()(const T &value)
      {
        write_value(out, value);
      }

      template <typename T>
      void
      operator()(const std::vector<T> &values)
      {
        write_vector(out, values);
      }

      void
      operator()(const std::vector<std::pair<double, std::string>> &records)
      {
        write_value(out, static_cast<std::uint64_t>(records.size()));
        for (const auto &[t, name] : records)
          {
            write_value(out, t);
            write_string(out, name);
          }
      }
    };

    /// Reads each field given to it, in the order Writer wrote them.
    struct Reader
    {
      std::istream &in;

      template <typename T>
      void
      operator()(T &value)
      {
        read_value(in, value);
      }

      template <typename T>
      void
      operator()(std::vector<T> &values)
      {
        read_vector(in, values);
      }

      void
      operator()(std::vector<std::pair<double, std::string>> &records)
      {
        std::uint64_t size = 0;
        read_value(in, size);
        records.clear();
        for (std::uint64_t r = 0; in && r < size; ++r)
          {
            double t = 0.;
            read_value(in, t);
            records.emplace_back(t, read_string(in));
          }
      }
    };

    /// The contents of a checkpoint after its header, in file order, each
    /// given to `field` (a Writer or a Reader). The one list of what a
    /// checkpoint holds.
    template <typename Field, typename State, typename Cloud>
    void
    for_each_field(Field &&field, State &state, Cloud &particles)
    {
      field(state.time);
      field(state.step);
      field(state.step_cuts);
      field(state.total_picard);
      field(state.steps_at_iteration_limit);
      field(state.steps_on_chord);
      field(state.inserted);
      field(state.removed);
      field(state.remeshes);
      field(state.initial_area);
      field(state.last_time_step);
      field(state.has_flowed);
      field(state.wall_time);
      field(state.time_series_bytes);
      field(state.vtu_records);
      field(state.edge_particle_ids);
      field(state.edge_velocities);
      field(state.position_at_remesh);
      field(state.interior_ids_at_remesh);

      field(particles.position);
      field(particles.velocity);
      field(particles.pressure);
      field(particles.accumulated_strain);
      field(particles.initial_position);
      field(particles.kind);
      field(particles.id);
      field(particles.next_id);
    }
  } // namespace



  template <int dim>
  void
  save_checkpoint(const std::string        &filename,
                  const RunState           &state,
                  const ParticleCloud<dim> &particles)
  {
    write_atomically(
      filename,
      [&](std::ostream &out) {
        write_string(out, checkpoint_magic);
        write_value(out, checkpoint_version);
        write_value(out, static_cast<std::uint32_t>(dim));
        for_each_field(Writer{out}, state, particles);
      },
      std::ios::out | std::ios::binary);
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
    const std::string not_ours =
      "--restart: '" + filename + "' is not a checkpoint of this program version";
    const std::string damaged = "--restart: '" + filename + "' is truncated or damaged";
    bool magic_ok = false; // read_string() throws on a file too short for it
    try
      {
        magic_ok = read_string(in) == checkpoint_magic;
      }
    catch (const InputError &)
      {}
    std::uint32_t version = 0, file_dim = 0;
    read_value(in, version);
    read_value(in, file_dim);
    if (!magic_ok || version != checkpoint_version || file_dim != dim)
      throw InputError(not_ours);

    try
      {
        for_each_field(Reader{in}, state, particles);
      }
    catch (const InputError &)
      {
        throw InputError(damaged);
      }
    if (!in)
      throw InputError(damaged);
  }



  template void
  save_checkpoint(const std::string &, const RunState &, const ParticleCloud<2> &);
  template void
  load_checkpoint(const std::string &, RunState &, ParticleCloud<2> &);
} // namespace PFEM

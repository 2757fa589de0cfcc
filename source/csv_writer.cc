#include <pfem/csv_writer.h>
#include <pfem/parameters.h>

#include <cstdio>
#include <filesystem>
#include <iomanip>

namespace PFEM
{
  void
  CsvWriter::open(const std::string &name, const std::vector<std::string> &columns)
  {
    filename = name;
    file.open(filename + ".part");
    if (!file)
      throw InputError("Output/Directory: cannot write '" + filename + "'");
    n_columns = columns.size();
    for (std::size_t c = 0; c < columns.size(); ++c)
      file << (c ? "," : "") << columns[c];
    file << '\n' << std::setprecision(10);
  }


  void
  CsvWriter::reopen(const std::string              &name,
                    const std::vector<std::string> &columns,
                    const unsigned long long        bytes)
  {
    namespace fs = std::filesystem;
    filename = name;
    const std::string part = filename + ".part";
    std::error_code   error;
    if (!fs::exists(part) && fs::exists(filename))
      fs::rename(filename, part, error);
    if (error || !fs::exists(part) || fs::file_size(part) < bytes)
      throw InputError("--restart: '" + filename +
                       "' is missing or shorter than at the checkpoint");
    fs::resize_file(part, bytes, error);
    file.open(part, std::ios::app);
    if (error || !file)
      throw InputError("Output/Directory: cannot write '" + filename + "'");
    n_columns = columns.size();
    file << std::setprecision(10);
  }


  unsigned long long
  CsvWriter::size()
  {
    return static_cast<unsigned long long>(file.tellp());
  }


  void
  CsvWriter::finish()
  {
    file.close();
    std::rename((filename + ".part").c_str(), filename.c_str());
  }


  void
  CsvWriter::write_row(const std::vector<double> &values)
  {
    for (std::size_t c = 0; c < n_columns; ++c)
      file << (c ? "," : "") << (c < values.size() ? values[c] : 0.);
    file << std::endl;
  }


  void
  write_atomically(const std::string                         &filename,
                   const std::function<void(std::ostream &)> &write,
                   const std::ios::openmode                   mode)
  {
    const std::string temporary = filename + ".tmp";
    {
      std::ofstream file(temporary, mode);
      if (file)
        write(file);
      if (!file)
        throw InputError("Output/Directory: cannot write '" + filename + "'");
    }
    std::rename(temporary.c_str(), filename.c_str());
  }


  void
  write_summary(const std::string                                      &filename,
                const std::vector<std::pair<std::string, std::string>> &rows)
  {
    write_atomically(filename, [&](std::ostream &file) {
      file << "name,value\n";
      for (const auto &[name, value] : rows)
        file << name << ',' << value << '\n';
    });
  }
} // namespace PFEM

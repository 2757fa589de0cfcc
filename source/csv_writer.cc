#include <pfem/csv_writer.h>
#include <pfem/parameters.h>

#include <cstdio>
#include <iomanip>

namespace PFEM
{
  void
  CsvWriter::open(const std::string &filename, const std::vector<std::string> &columns)
  {
    file.open(filename);
    if (!file)
      throw InputError("Output/Directory: cannot write '" + filename + "'");
    n_columns = columns.size();
    for (std::size_t c = 0; c < columns.size(); ++c)
      file << (c ? "," : "") << columns[c];
    file << '\n' << std::setprecision(10);
  }


  void
  CsvWriter::write_row(const std::vector<double> &values)
  {
    for (std::size_t c = 0; c < n_columns; ++c)
      file << (c ? "," : "") << (c < values.size() ? values[c] : 0.);
    file << std::endl;
  }


  void
  write_summary(const std::string                                      &filename,
                const std::vector<std::pair<std::string, std::string>> &rows)
  {
    const std::string temporary = filename + ".tmp";
    {
      std::ofstream file(temporary);
      if (!file)
        throw InputError("Output/Directory: cannot write '" + filename + "'");
      file << "name,value\n";
      for (const auto &[name, value] : rows)
        file << name << ',' << value << '\n';
    }
    std::rename(temporary.c_str(), filename.c_str());
  }
} // namespace PFEM

#include <pfem/rheology.h>

#include <functional>
#include <map>

namespace PFEM
{
  NewtonianRheology::NewtonianRheology(const double viscosity)
    : viscosity(viscosity)
  {}



  ViscosityResponse
  NewtonianRheology::evaluate(const RheologyInput &) const
  {
    ViscosityResponse response;
    response.viscosity = viscosity;
    return response;
  }



  namespace
  {
    using RheologyFactory =
      std::function<std::unique_ptr<Rheology>(const Parameters::Material &)>;

    /// Every law the input file may name, with how to build it. A new law
    /// adds one entry here.
    const std::map<std::string, RheologyFactory> &
    rheology_registry()
    {
      static const std::map<std::string, RheologyFactory> registry = {
        {"newtonian", [](const Parameters::Material &material) {
           return std::make_unique<NewtonianRheology>(
             material.newtonian_viscosity);
         }}};
      return registry;
    }



    std::string
    allowed_rheology_names()
    {
      std::string names;
      for (const auto &entry : rheology_registry())
        names += (names.empty() ? "" : ", ") + entry.first;
      return names;
    }
  } // namespace



  std::unique_ptr<Rheology>
  create_rheology(const Parameters::Material &material)
  {
    const auto &registry = rheology_registry();
    const auto  law      = registry.find(material.rheology);
    if (law == registry.end())
      throw InputError("Material/Rheology: unknown law '" + material.rheology +
                       "'; allowed: " + allowed_rheology_names());
    return law->second(material);
  }
} // namespace PFEM

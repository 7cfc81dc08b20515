// frach2's parameter handling: defaults, documentation, strict XML reading, --set,
// validation messages that name the input and list what is valid.
#include "FracH2_AppParameters.hpp"
#include "FracH2_ApproximateInverse_decl.hpp"
#include "FracH2_H2Operator_decl.hpp"
#include "FracH2_TpetraTypes.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

namespace {
using namespace frach2::app;

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

std::string writeTemp(const std::string& name, const std::string& content) {
  const std::string path = testing::TempDir() + name;
  std::ofstream(path) << content;
  return path;
}

TEST(Parameters, DefaultsAreTheDefaultProblem) {
  auto p = defaultParameters();
  EXPECT_EQ(p->get<std::string>("Problem"), "Case 2 steady");
  EXPECT_EQ(p->sublist("Discretization").get<double>("Alpha"), 1.5);
  EXPECT_EQ(p->sublist("Discretization").get<int>("Nx"), 81);
  EXPECT_EQ(p->sublist("Operator").get<std::string>("Type"), "Dense");
  EXPECT_EQ(p->sublist("Case 2 steady").sublist("Belos").get<double>("Convergence Tolerance"), 1e-10);
  // The default list validates against itself.
  EXPECT_NO_THROW(validateAndFill(*p));
}

TEST(Parameters, HelpDocumentsEveryParameter) {
  const std::string help = parameterHelp();
  for (const auto& s : parameterSpecs()) {
    const auto slash = s.path.rfind('/');
    const std::string name = slash == std::string::npos ? s.path : s.path.substr(slash + 1);
    EXPECT_NE(help.find("  " + name + "  ("), std::string::npos) << s.path;
    EXPECT_FALSE(s.doc.empty()) << s.path;
  }
}

// One parameter list, one meaning: frach2's Operator/H2 and Case 2 steady/Approximate
// inverse entries are the library's getValidParameters() (same names, defaults and
// documentation; frach2 only appends notes), and frach2's default list holds the library's
// defaults.
TEST(Parameters, LibraryListsAreTheAppTable) {
  using namespace frach2;
  const auto p = defaultParameters();
  struct L {
    const char* prefix;
    Teuchos::RCP<const Teuchos::ParameterList> valid;
    const Teuchos::ParameterList* app;
  } lists[] = {
      {"Operator/H2/", H2Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters(),
       &p->sublist("Operator").sublist("H2")},
      {"Case 2 steady/Approximate inverse/", ApproximateInverse<Scalar, LocalOrdinal, GlobalOrdinal, Node>::getValidParameters(),
       &p->sublist("Case 2 steady").sublist("Approximate inverse")}};
  for (const auto& l : lists) {
    int n = 0;
    for (auto it = l.valid->begin(); it != l.valid->end(); ++it, ++n) {
      const std::string path = l.prefix + l.valid->name(it);
      const ParamSpec* spec = nullptr;
      for (const auto& s : parameterSpecs())
        if (s.path == path) spec = &s;
      ASSERT_NE(spec, nullptr) << path << " is in the library's list but not in frach2's";
      EXPECT_EQ(spec->doc.rfind(l.valid->entry(it).docString(), 0), 0u) << path << ": " << spec->doc;
      EXPECT_TRUE(l.app->getEntry(l.valid->name(it)) == l.valid->entry(it) ||
                  l.app->getEntry(l.valid->name(it)).getAny(false) == l.valid->entry(it).getAny(false))
          << path << ": frach2's default differs from the library's";
    }
    EXPECT_GT(n, 3) << l.prefix;
  }
}

TEST(Parameters, SetIsTypedAndStrict) {
  Teuchos::ParameterList user;
  applySetOption(user, "Discretization/Nx=41");
  applySetOption(user, "Discretization/Alpha=1.1");
  applySetOption(user, "Output/Progress=false");
  applySetOption(user, "Case 2 steady/Belos/Maximum Iterations=7");
  applySetOption(user, "Case 2 steady/Belos/Verbosity=0");
  auto p = validateAndFill(user);
  EXPECT_EQ(p->sublist("Discretization").get<int>("Nx"), 41);
  EXPECT_EQ(p->sublist("Discretization").get<double>("Alpha"), 1.1);
  EXPECT_FALSE(p->sublist("Output").get<bool>("Progress"));
  EXPECT_EQ(p->sublist("Case 2 steady").sublist("Belos").get<int>("Maximum Iterations"), 7);
  EXPECT_NE(errorOf([&] { applySetOption(user, "Discretization/Nx=12abc"); }).find("\"12abc\" is not an int"),
            std::string::npos);
  EXPECT_NE(errorOf([&] { applySetOption(user, "Discretization/Nx"); }).find("expected \"Sublist/Name=value\""),
            std::string::npos);
  EXPECT_NE(errorOf([&] { applySetOption(user, "Output/Progress=maybe"); }).find("not a bool"), std::string::npos);
}

TEST(Parameters, ValidationNamesTheInputAndWhatIsValid) {
  Teuchos::ParameterList user;
  user.sublist("Discretization").set("Alhpa", 1.5);
  const std::string e = errorOf([&] { validateAndFill(user); });
  EXPECT_NE(e.find("unknown parameter \"Discretization/Alhpa\""), std::string::npos) << e;
  EXPECT_NE(e.find("\"Alpha\""), std::string::npos) << e;
  Teuchos::ParameterList u2;
  u2.sublist("Discretization").set("Alpha", 2.0);
  EXPECT_NE(errorOf([&] { validateAndFill(u2); }).find("expected 0 < value < 2"), std::string::npos);
  Teuchos::ParameterList u3;
  u3.sublist("Discretization").set("Nx", 41.0);
  EXPECT_NE(errorOf([&] { validateAndFill(u3); }).find("has type double, expected int"), std::string::npos);
  Teuchos::ParameterList u4;
  u4.sublist("Case 2 steady").sublist("Belos").set("Maximum Iteration", 5);
  const std::string e4 = errorOf([&] { validateAndFill(u4); });
  EXPECT_NE(e4.find("Belos CG has no parameter \"Maximum Iteration\""), std::string::npos) << e4;
  EXPECT_NE(e4.find("Maximum Iterations"), std::string::npos) << e4;
  Teuchos::ParameterList u5;
  u5.set("Problem", std::string("Case 3"));
  EXPECT_NE(errorOf([&] { validateAndFill(u5); }).find("is not one of"), std::string::npos);
}

TEST(Parameters, XmlFileIsReadStrictly) {
  const auto good = writeTemp("good.xml",
                              "<ParameterList name=\"FracH2\"><ParameterList name=\"Discretization\">"
                              "<Parameter name=\"Nx\" type=\"int\" value=\"21\"/></ParameterList></ParameterList>");
  auto user = readParameterFile(good);
  EXPECT_EQ(validateAndFill(*user)->sublist("Discretization").get<int>("Nx"), 21);
  const auto dup = writeTemp("dup.xml",
                             "<ParameterList name=\"FracH2\"><Parameter name=\"Problem\" type=\"string\" "
                             "value=\"Case 1 transient\"/><Parameter name=\"Problem\" type=\"string\" "
                             "value=\"Case 2 steady\"/></ParameterList>");
  EXPECT_NE(errorOf([&] { readParameterFile(dup); }).find("\"Problem\" is given twice"), std::string::npos);
  const auto garbage = writeTemp("garbage.xml",
                                 "<ParameterList name=\"FracH2\"><ParameterList name=\"Discretization\">"
                                 "<Parameter name=\"Alpha\" type=\"double\" value=\"1.5e\"/></ParameterList>"
                                 "</ParameterList>");
  EXPECT_NE(errorOf([&] { readParameterFile(garbage); }).find("\"1.5e\" is not a double"), std::string::npos);
  const auto broken = writeTemp("broken.xml", "<ParameterList name=\"FracH2\"><Parameter name=\"x\"");
  EXPECT_NE(errorOf([&] { readParameterFile(broken); }).find("malformed XML"), std::string::npos);
  EXPECT_NE(errorOf([&] { readParameterFile("/nonexistent/x.xml"); }).find("cannot open"), std::string::npos);
  EXPECT_TRUE(userGave(*user, "Discretization/Nx"));
  EXPECT_FALSE(userGave(*user, "Discretization/Alpha"));
}

}  // namespace

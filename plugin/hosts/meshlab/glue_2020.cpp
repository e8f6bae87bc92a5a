// SPDX-License-Identifier: GPL-3.0-or-later
#include "glue_2020.h"
#include "symfilter_common.h"

#include <cstring>

using namespace symfilter;

SymfilterPlugin::SymfilterPlugin()
{
    for (int i = 0; i < filterCount(); ++i) typeList << i;
    for (FilterIDType id : types()) actionList << new QAction(filterName(id), this);
}

QString SymfilterPlugin::pluginName() const { return "FilterSymfilter"; }
QString SymfilterPlugin::filterName(FilterIDType f) const { return filters()[f].label; }
QString SymfilterPlugin::filterInfo(FilterIDType f) const { return filters()[f].info; }

MeshFilterInterface::FilterClass SymfilterPlugin::getClass(QAction* a)
{
    return FilterClass(filters()[ID(a)].meshlab_class);
}

void SymfilterPlugin::initParameterSet(QAction* a, MeshModel&, RichParameterList& list)
{
    const SfFilter& f = filters()[ID(a)];
    for (int i = 0; i < f.param_count; ++i) {
        const SfParam& p = f.params[i];
        QString name = p.name, text = p.default_text, doc = p.doc;
        QString label = *p.unit ? QString("%1 [%2]").arg(name, p.unit) : name;
        if (!std::strcmp(p.type, "bool")) list.addParam(RichBool(name, text == "true", label, doc));
        else if (!std::strcmp(p.type, "int")) list.addParam(RichInt(name, text.toInt(), label, doc));
        else if (!std::strcmp(p.type, "float") && p.has_range)
            list.addParam(RichDynamicFloat(name, text.toFloat(), float(p.min), float(p.max), label, doc));
        else if (!std::strcmp(p.type, "float")) list.addParam(RichFloat(name, text.toFloat(), label, doc));
        else if (!std::strcmp(p.type, "choice")) list.addParam(RichEnum(name, choices(p).indexOf(text), choices(p), label, doc));
        else list.addParam(RichString(name, text, label, doc + " (a length: model units, or e.g. 2% of the bbox diagonal)"));
    }
}

bool SymfilterPlugin::applyFilter(QAction* a, MeshDocument& md, const RichParameterList& par, vcg::CallBackPos*)
{
    const SfFilter& f = filters()[ID(a)];
    QMap<QString, QString> args;
    for (int i = 0; i < f.param_count; ++i)
        if (par.hasParameter(f.params[i].name))
            args[f.params[i].name] = paramText(f.params[i], par.getParameterByName(f.params[i].name).value());
    Outcome out = run(f, args, md);
    for (const QString& line : out.log) Log("%s", qUtf8Printable(line));
    if (!out.ok) {
        // meshlabserver prints only "Problem with filter": say why on stderr too
        fprintf(stderr, "%s\n", qUtf8Printable(out.error));
        Log(GLLogStream::WARNING, "%s", qUtf8Printable(out.error));
        errorMessage = out.error;
        return false;
    }
    return true;
}
